//! Issue 14's measurement of the paper's optimality claim (Section II, Appendix II):
//! with c < r, do the spare degrees of redundancy of configuration control minimise the
//! kinetic energy integrated over the trajectory? Each task, its obstacles left out,
//! runs three ways on the same arm from the same start (`benches/src/optimality.rs`),
//! and the integrals are printed side by side, whatever they say.
//!
//! `cargo bench -p benches --bench optimality`

use arm_model::scenario::Scenario;
use benches::optimality::{run, Method};

fn main() {
    // c = 0, 1, 1 of r = 2.
    let tasks = [
        ("wrap", "wrap's circle"),
        ("wrap-oriented", "wrap's circle, orientation held"),
        ("elbow", "line, elbow height held"),
    ];
    println!("| task | c / r | method | KE integral (J s) | ratio | from 1 s on (J s) | ratio | X error max after 1 s (mm) | Z error max after 1 s |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, task) in tasks {
        let s = Scenario::resolve(name).expect("a shipped scenario");
        let c = s.equality.len();
        let runs = Method::ALL.map(|m| (m, run::<4>(&s, m)));
        let (whole, settled) = (runs[0].1.integral_j_s, runs[0].1.integral_after_1s_j_s);
        for (m, r) in runs {
            let z = if c > 0 { format!("{:.4}", r.z_error_max) } else { "-".into() };
            println!(
                "| {name} ({task}) | {c} / {} | {} | {:.1} | {:.3} | {:.1} | {:.3} | {:.1} | {z} |",
                s.redundancy(),
                m.name(),
                r.integral_j_s,
                r.integral_j_s / whole,
                r.integral_after_1s_j_s,
                r.integral_after_1s_j_s / settled,
                1e3 * r.error_max_m,
            );
        }
    }
}
