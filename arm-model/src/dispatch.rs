//! Runtime link count to compile-time size.
//!
//! The loop uses nalgebra's static sizes (no heap, fully unrolled), but the number of
//! links comes from the scenario file. `with_links!` turns one into the other: it
//! expands its body once per supported size, with `N` bound as a const.

/// Runs `$body` with `const $n: usize` equal to the runtime value `$links`.
///
/// Evaluates to `Some(body)` for a supported count and `None` otherwise.
///
/// ```
/// use arm_model::with_links;
/// fn zeros<const N: usize>() -> usize { arm_model::Joints::<N>::zeros().len() }
/// assert_eq!(with_links!(5, N => zeros::<N>()), Some(5));
/// assert_eq!(with_links!(42, N => zeros::<N>()), None);
/// ```
#[macro_export]
macro_rules! with_links {
    ($links:expr, $n:ident => $body:expr) => {{
        match $links {
            3 => {
                const $n: usize = 3;
                Some($body)
            }
            4 => {
                const $n: usize = 4;
                Some($body)
            }
            5 => {
                const $n: usize = 5;
                Some($body)
            }
            6 => {
                const $n: usize = 6;
                Some($body)
            }
            7 => {
                const $n: usize = 7;
                Some($body)
            }
            8 => {
                const $n: usize = 8;
                Some($body)
            }
            _ => None,
        }
    }};
}
