//! What the outside obstacle input brought a run, as the record keeps it: each input
//! applied (`run.mcap`'s `/obstacle_input`, read back by replay), each refused and why,
//! the run's tallies, and an outside obstacle that expired. The supervisor's merge of
//! the input into the sets (`supervisor/src/obstacle_input.rs`) produces them.

use arm_model::scenario::ObstacleInputSpec;
use arm_model::MAX_OBSTACLES;
use arrayvec::ArrayVec;
use ipc_types::{InputObstacle, ObstacleInput};
use serde::{Deserialize, Serialize};
use transport::convert::{input_from_wire, InputError, Sighting};

/// An outside obstacle that was not refreshed within its lifetime.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expired {
    pub id: u32,
    /// Sim time of its last sighting.
    pub seen_at_s: f64,
    pub lifetime_s: f64,
}

/// Why an outside input was refused. Nothing of a refused input reaches a set.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("{0}")]
    Field(#[from] InputError),
    #[error("the run declares no [obstacle_input]")]
    NotDeclared,
    #[error("stamp_ns = {0} is 0 or later than this machine's clock")]
    Future(u64),
    #[error("obstacles[{0}] (id {1}) came after its lifetime had passed")]
    Late(usize, u32),
    #[error("obstacles[{0}] (id {1}) is older than the sighting it would replace")]
    OutOfOrder(usize, u32),
}

/// An accepted input, as `run.mcap` records it (`/obstacle_input`) and replay reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AppliedInput {
    /// The first cycle whose set holds it.
    pub from_cycle: u64,
    /// Sim time of its stamp.
    pub t_s: f64,
    /// The publisher's seq and stamp, as sent.
    pub seq: u64,
    pub stamp_ns: u64,
    /// Its obstacles, as they came.
    pub obstacles: Vec<InputObstacle>,
}

impl AppliedInput {
    /// Its sightings, checked again as the supervisor checked them (a record is a file,
    /// and a file may be damaged).
    pub fn sightings<const D: usize>(
        &self,
        declared: Option<&ObstacleInputSpec>,
        out: &mut ArrayVec<Sighting<D>, MAX_OBSTACLES>,
    ) -> Result<(), InputError> {
        let mut input = ObstacleInput { count: self.obstacles.len() as u32, ..Default::default() };
        if let Some(slots) = input.obstacles.get_mut(..self.obstacles.len()) {
            slots.copy_from_slice(&self.obstacles);
        }
        let (ids, max_lifetime) = declared.map_or((&[][..], 0.0), |i| (&i.ids[..], i.max_lifetime_s));
        input_from_wire(&input, ids, max_lifetime, out)
    }
}

/// What the input service brought over a run, for `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InputStats {
    pub accepted: u64,
    pub rejected: u64,
    /// Outside obstacles that left the sets unrefreshed.
    pub expired: u64,
    /// The first refusal, said as a sentence.
    pub first_rejection: Option<String>,
}
