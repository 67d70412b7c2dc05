//! The obstacle sets the controller has received, by the cycle they are for
//! (docs/architecture.md, "One cycle", step 5): in lockstep the set for the state's
//! cycle exactly, so runs are deterministic; in realtime the newest set, extrapolated by
//! its velocity.

use arm_model::obstacle::Obstacle;
pub use arm_model::obstacle::ObstacleList;

/// Sets kept: the supervisor publishes at most this far ahead.
pub const FEED_DEPTH: usize = 256;

#[derive(Debug, Clone)]
struct Entry<const D: usize> {
    seq: u64,
    sim_time_s: f64,
    obstacles: ObstacleList<D>,
}

/// The sets of a planar (`D = 2`) or a spatial (`D = 3`) run.
#[derive(Debug, Clone)]
pub struct ObstacleFeed<const D: usize = 2> {
    slots: [Option<Entry<D>>; FEED_DEPTH],
    newest: Option<u64>,
}

impl<const D: usize> Default for ObstacleFeed<D> {
    fn default() -> Self {
        ObstacleFeed { slots: core::array::from_fn(|_| None), newest: None }
    }
}

impl<const D: usize> ObstacleFeed<D> {
    pub fn insert(&mut self, seq: u64, sim_time_s: f64, obstacles: &[Obstacle<D>]) {
        let slot = &mut self.slots[(seq % FEED_DEPTH as u64) as usize];
        let list = slot.get_or_insert_with(|| Entry { seq, sim_time_s, obstacles: ObstacleList::new() });
        list.seq = seq;
        list.sim_time_s = sim_time_s;
        list.obstacles.clear();
        list.obstacles.extend(obstacles.iter().copied());
        self.newest = Some(self.newest.map_or(seq, |n| n.max(seq)));
    }

    /// The set published for cycle `seq`, if it is here.
    pub fn exact(&self, seq: u64) -> Option<&[Obstacle<D>]> {
        match &self.slots[(seq % FEED_DEPTH as u64) as usize] {
            Some(e) if e.seq == seq => Some(&e.obstacles),
            _ => None,
        }
    }

    /// The newest set, each obstacle moved along its velocity to time `t`. False when
    /// no set has arrived yet.
    pub fn newest_at(&self, t: f64, out: &mut ObstacleList<D>) -> bool {
        out.clear();
        let Some(e) = self.newest.and_then(|n| self.slots[(n % FEED_DEPTH as u64) as usize].as_ref()) else {
            return false;
        };
        let dt = t - e.sim_time_s;
        out.extend(e.obstacles.iter().map(|o| Obstacle { position: o.position + o.velocity * dt, ..*o }));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_model::Vec2;

    fn moving(x: f64) -> Obstacle {
        let mut o = Obstacle::disk(Vec2::new(x, 0.0), 0.1, 0.2);
        o.velocity = Vec2::new(1.0, 0.0);
        o
    }

    #[test]
    fn exact_finds_only_the_set_for_that_cycle() {
        let mut f = ObstacleFeed::default();
        f.insert(3, 0.003, &[moving(1.0)]);
        assert_eq!(f.exact(3).map(|o| o[0].position.x), Some(1.0));
        assert!(f.exact(4).is_none());
        // A set FEED_DEPTH cycles later reuses the slot: the old one is gone.
        f.insert(3 + FEED_DEPTH as u64, 0.067, &[moving(2.0)]);
        assert!(f.exact(3).is_none());
    }

    #[test]
    fn newest_is_extrapolated_by_velocity() {
        let mut f = ObstacleFeed::default();
        let mut out = ObstacleList::new();
        assert!(!f.newest_at(0.0, &mut out));
        f.insert(10, 0.010, &[moving(1.0)]);
        f.insert(9, 0.009, &[moving(0.5)]);
        assert!(f.newest_at(0.012, &mut out));
        assert!((out[0].position.x - 1.002).abs() < 1e-12);
    }
}
