//! The geometry every process of the stack shares: the arm (planar, or spatial from its
//! URDF), its kinematics, the obstacles in the plane or in space, their critical points
//! and constraint rows, and the scenario files.
//!
//! Plain functions and small types, no IPC. Where the paper gives an equation, the
//! function that implements it cites the number:
//!
//! | paper | here |
//! |---|---|
//! | (27) forward kinematics, (28) end-effector Jacobian | [`kinematics`] (planar), [`spatial`] (spatial, capsules) |
//! | (29)-(32) Jacobian of a point on a link | [`kinematics::Pose::point_jacobian`], [`spatial::CapsulePose`] |
//! | (15), (17)-(20) critical points and the active test (disks, rectangles; spheres, boxes) | [`critical_point`] |
//! | (21), (22), (24) E_c, dE_c, J_c | [`constraints`] |
//! | (5)-(6) Y = [X; Z], Z = g(theta): equality constraints and their Jacobian rows | [`equality`] |
//! | joint limits as inequality constraints, (13)-(14) with a boundary layer | [`joint_limits`] |
//! | Section III: c active constraints against the redundancy r, clearances, as the supervisor observes them | [`monitor`] |
//! | what those need of any arm: its links as segments | [`links`] |
//! | Section IV desired paths and obstacle motion | [`path`] |
//! | scenario files: planar, spatial (an arm from its URDF), the tables both share, the bounds on their values, the shipped ones | [`scenario`], [`spatial_scenario`], [`urdf`], [`sections`], [`bounds`], [`builtin`] |

pub mod bounds;
pub mod builtin;
pub mod constraints;
pub mod critical_point;
pub mod dispatch;
pub mod equality;
pub mod joint_limits;
pub mod kinematics;
pub mod links;
pub mod monitor;
pub mod obstacle;
pub mod path;
pub mod scenario;
pub mod sections;
pub mod spatial;
pub mod spatial_scenario;
pub mod urdf;

pub use nalgebra;

/// A point or direction in the plane of the arm.
pub type Vec2 = nalgebra::Vector2<f64>;
/// A joint-space vector of an `N`-link arm.
pub type Joints<const N: usize> = nalgebra::SVector<f64, N>;

/// Most links an arm may have. Fixed so that wire types and buffers have static sizes.
pub const MAX_LINKS: usize = 8;
/// Fewest links: the end-effector task has m = 2, and the arm must be redundant.
pub const MIN_LINKS: usize = 3;
/// Most obstacles in one scenario (and in one obstacle-set sample).
pub const MAX_OBSTACLES: usize = 8;
/// Task-space dimension m of the end-effector position task.
pub const TASK_DIM: usize = 2;
