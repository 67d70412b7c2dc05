//! The simulated arm: one implementation of the driver contract (docs/driver-guide.md).
//!
//! [`dynamics`] derives the equations of motion (25) for any planar chain of thin rods;
//! [`spatial_dynamics`] those of a spatial arm from its URDF, with gravity
//! (docs/architecture.md, "Spatial arms"); [`simulator`] integrates either one control
//! period at a time.

pub mod cycle;
pub mod driver;
pub mod dynamics;
pub mod guard;
pub mod simulator;
pub mod spatial_dynamics;
pub mod watchdog;

pub use dynamics::ArmDynamics;
pub use simulator::{Dynamics, Simulator};
pub use spatial_dynamics::SpatialDynamics;
