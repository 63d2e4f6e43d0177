//@ Batch entry points appended to harness.cpp by ugvhdl.sim.verilated_batch (compile_model's extra_cpp).
//@ Lines that start with "//@" are template comments, dropped when read. It uses the harness's Model, PortRef,
//@ cycle(), GUARD and UGV_API; the only placeholder is @PREFIX@, the model's class name (V<top>). cycle_fast()
//@ drives the port named clk, the clock of the generated controller. The macro UGV_PHASES is defined ahead of
//@ this text by verilator.py (internal_entry_points) from what the generated model defines.

// ugvhdl.sim.verilated_batch: many instances of the model, stepped one controller sample per call.
#include <vector>
#include "@PREFIX@___024root.h"
// UGV_PHASES is defined (before this text) by the Python side when the generated model has the scheduling
// functions below with exactly these signatures; else the harness uses eval() as any Verilator caller does.
#ifndef UGV_PHASES
#define UGV_PHASES 0
#endif
// The model's root eval, called without eval_step()'s per-call bookkeeping (deleting SystemVerilog class
// objects, flushing the multi-threaded message queue: the generated controller has neither).
extern void @PREFIX@___024root___eval(@PREFIX@___024root* vlSelf) __attribute__((weak));
#if UGV_PHASES
// Verilator's eval() is: settle the input-combinational logic ("ico", forced on every call, since Verilator
// cannot know whether an input changed), then the active/NBA loop (edges found, flops updated, the logic
// after them settled). When no input has changed since the last eval, the ico logic would compute what it
// already holds, so settle() runs the active/NBA loop alone: the same scheduling, without the redundant pass.
extern bool @PREFIX@___024root___eval_phase__act(@PREFIX@___024root* vlSelf);
extern bool @PREFIX@___024root___eval_phase__nba(@PREFIX@___024root* vlSelf);
#endif
namespace {
struct Batch { std::vector<Model*> models; };

// The whole eval, after inputs changed (after the first eval(), which also initialised the model).
inline void eval_fast(Model* m) {
    if (&@PREFIX@___024root___eval) {
        @PREFIX@___024root___eval(m->top->rootp);
    } else {
        m->top->eval();
    }
}

// An eval with every input but the clock as at the last eval.
inline void settle(Model* m) {
#if UGV_PHASES
    @PREFIX@___024root* const r = m->top->rootp;
    for (int nba = 0;; ++nba) {
        if (nba > 10000) VL_FATAL_MT("ugv_batch", 0, "", "the NBA region did not converge");
        for (int act = 0; @PREFIX@___024root___eval_phase__act(r); ++act) {
            if (act > 10000) VL_FATAL_MT("ugv_batch", 0, "", "the active region did not converge");
        }
        if (!@PREFIX@___024root___eval_phase__nba(r)) break;
    }
#else
    eval_fast(m);
#endif
}

// One clock cycle: the rising edge with the inputs just written (a full eval), the falling edge settled.
inline void cycle_inputs(Model* m) {
    m->top->clk = 1;
    eval_fast(m);
    m->top->clk = 0;
    settle(m);
    ++m->cycles;
}

// One clock cycle with the inputs unchanged since the last eval: both edges settled without the ico pass.
inline void cycle_fast(Model* m) {
    m->top->clk = 1;
    settle(m);
    m->top->clk = 0;
    settle(m);
    ++m->cycles;
}

inline uint64_t width_mask(int w) { return w >= 64 ? ~0ULL : ((1ULL << w) - 1); }
inline void put(const PortRef& p, int64_t v, int w) {
    const uint64_t raw = static_cast<uint64_t>(v) & width_mask(w);
    std::memcpy(p.addr, &raw, p.nbytes);
}
inline int64_t take(const PortRef& p, int w, int is_signed) {
    uint64_t raw = 0;
    std::memcpy(&raw, p.addr, p.nbytes);
    const uint64_t mask = width_mask(w);
    raw &= mask;
    if (is_signed && w < 64 && ((raw >> (w - 1)) & 1ULL)) raw |= ~mask;
    return static_cast<int64_t>(raw);
}
}  // namespace

UGV_API void ugv_batch_destroy(void* h) {
    Batch* b = static_cast<Batch*>(h);
    for (Model* m : b->models) ugv_destroy(m);
    delete b;
}

UGV_API void* ugv_batch_create(int n) {
    Batch* b = new Batch;
    for (int i = 0; i < n; ++i) {
        void* m = ugv_create();
        if (!m) { ugv_batch_destroy(b); return nullptr; }
        b->models.push_back(static_cast<Model*>(m));
    }
    return b;
}

// Hold reset (port index `rst`) for one cycle in every model.
UGV_API int ugv_batch_reset(void* h, int rst) {
    Batch* b = static_cast<Batch*>(h);
    GUARD(
        for (Model* m : b->models) {
            put(m->ports[rst], 1, 1);
            cycle(m);
            put(m->ports[rst], 0, 1);
        }
        return 0;
    )
}

// One sample for every model: inputs in[j*nin + i] to port in_port[i]; start pulsed; clocked until `done`;
// outputs out[j*nout + o] from port out_port[o]. Returns the cycles of the first model, -2 on a timeout.
UGV_API int64_t ugv_batch_step(void* h, int nin, const int* in_port, const int* in_width, const int64_t* in,
                               int nout, const int* out_port, const int* out_width, const int* out_signed,
                               int64_t* out, int start, int done, uint64_t max_cycles) {
    Batch* b = static_cast<Batch*>(h);
    int64_t first = -1;
    GUARD(
        const int n = static_cast<int>(b->models.size());
        for (int j = 0; j < n; ++j) {
            Model* m = b->models[j];
            for (int i = 0; i < nin; ++i) put(m->ports[in_port[i]], in[j * nin + i], in_width[i]);
            put(m->ports[start], 1, 1);
            cycle_inputs(m);
            put(m->ports[start], 0, 1);
            eval_fast(m);  // start fell: settle everything before done is read
            const PortRef d = m->ports[done];
            uint64_t k = 0;
            for (;; ++k) {
                uint8_t v = 0;
                std::memcpy(&v, d.addr, 1);
                if (v & 1) break;
                if (k == max_cycles) return -2;
                cycle_fast(m);
            }
            if (j == 0) first = static_cast<int64_t>(k + 1);
            for (int o = 0; o < nout; ++o) out[j * nout + o] = take(m->ports[out_port[o]], out_width[o], out_signed[o]);
        }
        return first;
    )
}
