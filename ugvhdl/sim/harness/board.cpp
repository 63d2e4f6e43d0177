//@ Board-level entry points appended to harness.cpp by ugvhdl.sim.board_level (compile_model's extra_cpp).
//@ Lines that start with "//@" are template comments, dropped when read. It uses the harness's Model, PortRef,
//@ GUARD and UGV_API; the only placeholder is @PREFIX@, the model's class name (V<top>), whose clock port is
//@ clk. The macro UGV_PHASES is defined ahead of this text by verilator.py (internal_entry_points).

// ugvhdl.sim.board_level: many cycles per call, with every change of the watched output pins recorded.
#include "@PREFIX@___024root.h"
#ifndef UGV_PHASES
#define UGV_PHASES 0
#endif
extern void @PREFIX@___024root___eval(@PREFIX@___024root* vlSelf) __attribute__((weak));
#if UGV_PHASES
extern bool @PREFIX@___024root___eval_phase__act(@PREFIX@___024root* vlSelf);
extern bool @PREFIX@___024root___eval_phase__nba(@PREFIX@___024root* vlSelf);
#endif
namespace {
// The whole eval (the inputs changed since the last one).
inline void board_eval(Model* m) {
    if (&@PREFIX@___024root___eval) {
        @PREFIX@___024root___eval(m->top->rootp);
    } else {
        m->top->eval();
    }
}

// An eval with every input but the clock as at the last one: the active/NBA loop without the ico pass
// (as in batch.cpp: the same scheduling, without recomputing what the unchanged inputs already give).
inline void board_settle(Model* m) {
#if UGV_PHASES
    @PREFIX@___024root* const r = m->top->rootp;
    for (int nba = 0;; ++nba) {
        if (nba > 10000) VL_FATAL_MT("ugv_board", 0, "", "the NBA region did not converge");
        for (int act = 0; @PREFIX@___024root___eval_phase__act(r); ++act) {
            if (act > 10000) VL_FATAL_MT("ugv_board", 0, "", "the active region did not converge");
        }
        if (!@PREFIX@___024root___eval_phase__nba(r)) break;
    }
#else
    board_eval(m);
#endif
}

inline uint8_t pin(const PortRef& p) { return *static_cast<const uint8_t*>(p.addr) & 1; }
}  // namespace

// Runs `n` cycles, the first with the inputs Python has just written, the others with them unchanged. After
// each cycle the 1-bit output ports `watch[0..nwatch)` are compared with their values before it; a change is
// recorded as the cycle count after that cycle (`at`) and the watch index times 2 plus the new level (`what`).
// Stops early when `cap` changes are recorded (Python reads the model's cycle count to see where). Returns
// the number of changes, or -1 on a fatal error.
UGV_API int64_t ugv_board_run(void* h, uint64_t n, int nwatch, const int* watch, uint64_t* at, uint8_t* what,
                              int64_t cap) {
    Model* m = static_cast<Model*>(h);
    int64_t got = 0;
    GUARD(
        uint8_t level[8] = {0};
        for (int w = 0; w < nwatch && w < 8; ++w) level[w] = pin(m->ports[watch[w]]);
        for (uint64_t i = 0; i < n; ++i) {
            m->top->clk = 1;
            if (i == 0) board_eval(m); else board_settle(m);
            m->top->clk = 0;
            board_settle(m);
            ++m->cycles;
            for (int w = 0; w < nwatch && w < 8; ++w) {
                const uint8_t v = pin(m->ports[watch[w]]);
                if (v != level[w]) {
                    level[w] = v;
                    at[got] = m->cycles;
                    what[got] = static_cast<uint8_t>(2 * w + v);
                    if (++got == cap) return got;
                }
            }
        }
        return got;
    )
}
