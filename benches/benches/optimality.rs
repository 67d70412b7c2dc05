//! The paper's optimality claim, measured (Section II, Appendix II; issues 14 and 26):
//! with c < r, do the spare degrees of redundancy of configuration control minimise the
//! kinetic energy integrated over the trajectory? Each task, its obstacles left out,
//! runs on the same arm from the same start (`benches/src/optimality.rs`): configuration
//! control, and the two resolved rates following the desired path and, like with like,
//! the path configuration control actually followed; with the scenario's friction and
//! with none (Appendix II neglects it). Then the integral's first variation along
//! configuration control's own trajectory, the paper's necessary condition. Every
//! figure is printed, whatever it says.
//!
//! `cargo bench -p benches --bench optimality`

use arm_model::scenario::Scenario;
use benches::optimality::{
    controlled, first_variation, frictionless, resolved, EnergyRun, Method, Reference,
};

fn main() {
    // c = 0, 1, 1 of r = 2.
    let tasks = [
        ("wrap", "wrap's circle"),
        ("wrap-oriented", "wrap's circle, orientation held"),
        ("elbow", "line, elbow height held"),
    ];
    println!("| task | c / r | friction | method | follows | KE integral (J s) | ratio | from 1 s on (J s) | ratio | X error max after 1 s (mm) | Z error max after 1 s |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut variations = Vec::new();
    for (name, task) in tasks {
        let shipped = Scenario::resolve(name).expect("a shipped scenario");
        for (friction, s) in [("scenario's", shipped.clone()), ("0", frictionless(&shipped))] {
            let c = s.equality.len();
            let cc = controlled::<4>(&s);
            let row = |method: Method, follows: &str, r: &EnergyRun| {
                let z = if c > 0 { format!("{:.4}", r.z_error_max) } else { "-".into() };
                println!(
                    "| {name} ({task}) | {c} / {} | {friction} | {} | {follows} | {:.2} | {:.3} | {:.2} | {:.3} | {:.1} | {z} |",
                    s.redundancy(),
                    method.name(),
                    r.integral_j_s,
                    r.integral_j_s / cc.run.integral_j_s,
                    r.integral_after_1s_j_s,
                    r.integral_after_1s_j_s / cc.run.integral_after_1s_j_s,
                    1e3 * r.error_max_m,
                );
            };
            row(Method::ConfigurationControl, "desired", &cc.run);
            for method in [Method::PseudoInverse, Method::InertiaWeighted] {
                row(method, "desired", &resolved::<4>(&s, method, Reference::Desired));
                row(method, "controlled", &resolved::<4>(&s, method, Reference::Followed(&cc.followed)));
            }
            variations.push((name, friction, cc.run.integral_j_s, first_variation::<4>(&s, &cc.states)));
        }
    }
    println!();
    println!(
        "| task | friction | configuration control's KE integral (J s) | largest first variation (J s/rad) |"
    );
    println!("|---|---|---|---|");
    for (name, friction, integral, variation) in variations {
        println!("| {name} | {friction} | {integral:.2} | {variation:.4} |");
    }
}
