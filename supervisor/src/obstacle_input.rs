//! Obstacles from outside the run (docs/obstacle-input.md): what perception, a script or the
//! Zenoh bridge publishes on the obstacle input service, checked, merged with the
//! scenario's obstacles into the set of each cycle, and timed out.
//!
//! [`Merge`] is the pure part: the scenario's obstacles at t, then every outside
//! obstacle held, moved on at its velocity from where it was seen, until its lifetime
//! ends. The supervisor and `supervisor replay` both build each cycle's set with it,
//! so a replay sees the sets the controller saw. [`ObstacleFeed`] is the supervisor's
//! side: it maps stamps to sim time, refuses what cannot be trusted, and keeps the sets
//! it published for the cycles still to be recorded.

use arm_model::obstacle::{Obstacle, ObstacleList, ObstaclePaths};
use arm_model::scenario::{ObstacleInputSpec, OnExpiry, Scenario};
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::MAX_OBSTACLES;
use arrayvec::ArrayVec;
use ipc_types::ObstacleInput;
use recording::input::{AppliedInput, Expired, InputStats, Rejection};
use std::sync::Arc;
use transport::convert::{input_from_wire, Sighting};

/// A stamp later than the supervisor's clock by more than this is refused: the
/// publishers share this machine's monotonic clock (the bridge stamps on arrival).
pub const FUTURE_TOLERANCE_NS: u64 = 1_000_000;
/// Cycles of sets kept for the rows still to be recorded: more than the window the sets
/// run ahead of the plant (192 in lockstep) and the rows' lag behind it.
const KEPT_SETS: usize = 512;

/// An outside obstacle held in the sets.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Held<const D: usize> {
    obstacle: Obstacle<D>,
    /// Sim time it was seen at.
    t0: f64,
    lifetime_s: f64,
}

/// The obstacle set of each instant: the scenario's, then the outside ones held; in
/// the plane (`D = 2`) or in space.
#[derive(Debug, Clone)]
pub struct Merge<const D: usize = 2> {
    paths: Arc<dyn ObstaclePaths<D>>,
    /// The declared ids, in the scenario's order; `held[i]` is `ids[i]`'s.
    ids: ArrayVec<u32, MAX_OBSTACLES>,
    held: [Option<Held<D>>; MAX_OBSTACLES],
}

impl Merge {
    pub fn new(scenario: &Scenario) -> Merge {
        Merge::of_paths(Arc::new(scenario.clone()), scenario.input_ids())
    }
}

impl<const D: usize> Merge<D> {
    /// The obstacles on `paths`, and room for the outside ones of `ids`.
    pub fn of_paths(paths: Arc<dyn ObstaclePaths<D>>, ids: &[u32]) -> Merge<D> {
        Merge { paths, ids: ids.iter().copied().take(MAX_OBSTACLES).collect(), held: [None; MAX_OBSTACLES] }
    }

    fn slot(&self, id: u32) -> Option<usize> {
        self.ids.iter().position(|&i| i == id)
    }

    /// Sightings made at sim time `t0` replace what was held of their ids.
    pub fn apply(&mut self, t0: f64, sightings: &[Sighting<D>]) {
        for s in sightings {
            if let Some(i) = self.slot(s.id) {
                self.held[i] = Some(Held { obstacle: s.obstacle, t0, lifetime_s: s.lifetime_s });
            }
        }
    }

    /// Sim time of the sighting held for `id`.
    pub fn seen_at(&self, id: u32) -> Option<f64> {
        self.slot(id).and_then(|i| self.held[i].map(|h| h.t0))
    }

    /// The set at `t`: the scenario's obstacles, then each outside one moved on to `t`.
    /// One whose lifetime has passed leaves the set and is handed to `expired`.
    pub fn set_at(&mut self, t: f64, out: &mut ObstacleList<D>, mut expired: impl FnMut(Expired)) {
        self.paths.obstacles_at(t, out);
        for (&id, slot) in self.ids.iter().zip(&mut self.held) {
            let Some(h) = *slot else { continue };
            if t > h.t0 + h.lifetime_s {
                *slot = None;
                expired(Expired { id, seen_at_s: h.t0, lifetime_s: h.lifetime_s });
                continue;
            }
            let mut o = h.obstacle;
            o.position += o.velocity * (t - h.t0);
            // The scenario leaves room for every declared id (checked at load).
            let _ = out.try_push(o);
        }
    }
}

/// The supervisor's obstacle sets, cycle by cycle, with the outside input merged in.
pub struct ObstacleFeed<const D: usize = 2> {
    merge: Merge<D>,
    declared: bool,
    max_lifetime_s: f64,
    on_expiry: OnExpiry,
    period_s: f64,
    kept: Box<[(u64, ObstacleList<D>)]>,
    /// The next cycle to build a set for, and to publish one for.
    built: u64,
    published: u64,
    /// A cycle's due time and sim time: a stamp is placed in sim time from it.
    anchor: (u64, f64),
    sightings: ArrayVec<Sighting<D>, MAX_OBSTACLES>,
    stats: InputStats,
}

impl ObstacleFeed {
    /// The sets of `scenario`'s run, whose cycle 0 is due at `start_ns`.
    pub fn new(scenario: &Scenario, start_ns: u64) -> ObstacleFeed {
        ObstacleFeed::of(Merge::new(scenario), scenario.obstacle_input.as_ref(), scenario.period_s, start_ns)
    }
}

impl ObstacleFeed<3> {
    /// The sets of a spatial run: its spheres and boxes, with the outside ones its
    /// `[obstacle_input]` declares.
    pub fn spatial(scenario: &SpatialScenario, start_ns: u64) -> ObstacleFeed<3> {
        let merge = Merge::of_paths(Arc::new(scenario.clone()), scenario.input_ids());
        ObstacleFeed::of(merge, scenario.obstacle_input.as_ref(), scenario.period_s, start_ns)
    }
}

impl<const D: usize> ObstacleFeed<D> {
    /// The sets `merge` builds, every `period_s`, with the outside input `input`
    /// declares (none: every input is refused).
    pub fn of(merge: Merge<D>, input: Option<&ObstacleInputSpec>, period_s: f64, start_ns: u64) -> Self {
        ObstacleFeed {
            merge,
            declared: input.is_some(),
            max_lifetime_s: input.map_or(0.0, |i| i.max_lifetime_s),
            on_expiry: input.map_or(OnExpiry::Abort, |i| i.on_expiry),
            period_s,
            kept: vec![(u64::MAX, ObstacleList::new()); KEPT_SETS].into_boxed_slice(),
            built: 0,
            published: 0,
            anchor: (start_ns, 0.0),
            sightings: ArrayVec::new(),
            stats: InputStats::default(),
        }
    }

    /// Cycle `seq` was due at `due_ns` (realtime; 0 in lockstep, which takes no input).
    pub fn on_cycle(&mut self, due_ns: u64, sim_time_s: f64) {
        if due_ns > 0 {
            self.anchor = (due_ns, sim_time_s);
        }
    }

    fn sim_time(&self, ns: u64) -> f64 {
        let (at_ns, at_t) = self.anchor;
        at_t + (ns as f64 - at_ns as f64) * 1e-9
    }

    /// An input read at `now_ns`: merged into the sets not built yet, or refused and
    /// counted.
    pub fn offer(&mut self, input: &ObstacleInput, now_ns: u64) -> Result<AppliedInput, Rejection> {
        let result = self.check(input, now_ns);
        match &result {
            Ok(_) => self.stats.accepted += 1,
            Err(why) => {
                self.stats.rejected += 1;
                self.stats.first_rejection.get_or_insert_with(|| why.to_string());
            }
        }
        result
    }

    fn check(&mut self, input: &ObstacleInput, now_ns: u64) -> Result<AppliedInput, Rejection> {
        if !self.declared {
            return Err(Rejection::NotDeclared);
        }
        input_from_wire(input, &self.merge.ids, self.max_lifetime_s, &mut self.sightings)?;
        if input.stamp_ns == 0 || input.stamp_ns > now_ns.saturating_add(FUTURE_TOLERANCE_NS) {
            return Err(Rejection::Future(input.stamp_ns));
        }
        let (t0, now) = (self.sim_time(input.stamp_ns), self.sim_time(now_ns));
        for (i, s) in self.sightings.iter().enumerate() {
            if t0 + s.lifetime_s < now {
                return Err(Rejection::Late(i, s.id));
            }
            if self.merge.seen_at(s.id).is_some_and(|held| held > t0) {
                return Err(Rejection::OutOfOrder(i, s.id));
            }
        }
        self.merge.apply(t0, &self.sightings);
        Ok(AppliedInput {
            from_cycle: self.built,
            t_s: t0,
            seq: input.seq,
            stamp_ns: input.stamp_ns,
            obstacles: input.obstacles[..self.sightings.len()].to_vec(),
        })
    }

    /// Builds the sets up to cycle `upto`; an outside obstacle that expires on the way
    /// is counted, and returned (the first) when the scenario says to abort for it.
    pub fn build_until(&mut self, upto: u64) -> Option<Expired> {
        let mut abort = None;
        while self.built <= upto {
            let k = self.built;
            let slot = &mut self.kept[k as usize % KEPT_SETS];
            slot.0 = k;
            let (stats, on_expiry) = (&mut self.stats, self.on_expiry);
            self.merge.set_at(k as f64 * self.period_s, &mut slot.1, |e| {
                stats.expired += 1;
                if on_expiry == OnExpiry::Abort {
                    abort.get_or_insert(e);
                }
            });
            self.built += 1;
        }
        abort
    }

    /// The sets built but not yet handed to `publish`, in cycle order (a set no longer
    /// kept is skipped: its cycle has long passed).
    pub fn publish<E>(
        &mut self,
        mut publish: impl FnMut(u64, f64, &ObstacleList<D>) -> Result<(), E>,
    ) -> Result<(), E> {
        self.published = self.published.max(self.built.saturating_sub(KEPT_SETS as u64));
        while self.published < self.built {
            let k = self.published;
            publish(k, k as f64 * self.period_s, &self.kept[k as usize % KEPT_SETS].1)?;
            self.published += 1;
        }
        Ok(())
    }

    /// The set built for cycle `k`, if it is still kept.
    pub fn set(&self, k: u64) -> Option<&ObstacleList<D>> {
        let (at, set) = &self.kept[k as usize % KEPT_SETS];
        (*at == k).then_some(set)
    }

    pub fn stats(&self) -> &InputStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{InputObstacle, ObstacleKind};

    const MS: u64 = 1_000_000;
    const START: u64 = 1_000_000 * MS;

    fn scenario(on_expiry: &str) -> Scenario {
        let mut s = Scenario::resolve("outside-obstacles").unwrap();
        s.obstacle_input.as_mut().unwrap().on_expiry = match on_expiry {
            "remove" => OnExpiry::Remove,
            _ => OnExpiry::Abort,
        };
        s
    }

    fn disk(id: u32, x: f64, vx: f64, lifetime_s: f64) -> InputObstacle {
        InputObstacle {
            id,
            kind: ObstacleKind::Disk.wire(),
            position: [x, 1.0, 0.0],
            velocity: [vx, 0.0, 0.0],
            radius: 0.1,
            soi: 0.3,
            lifetime_s,
            ..Default::default()
        }
    }

    fn input(stamp_ns: u64, obstacles: &[InputObstacle]) -> ObstacleInput {
        let mut m = ObstacleInput { seq: 1, stamp_ns, count: obstacles.len() as u32, ..Default::default() };
        m.obstacles[..obstacles.len()].copy_from_slice(obstacles);
        m
    }

    #[test]
    fn an_outside_disk_moves_on_from_where_it_was_seen_and_expires_after_its_lifetime() {
        let mut feed = ObstacleFeed::new(&scenario("abort"), START);
        assert_eq!(feed.build_until(9), None);
        // Seen at t = 0.010 s (its stamp), merged from cycle 10 on.
        let applied =
            feed.offer(&input(START + 10 * MS, &[disk(2, 1.0, 2.0, 0.05)]), START + 11 * MS).unwrap();
        assert_eq!((applied.from_cycle, applied.t_s), (10, 0.010));
        assert_eq!(feed.set(9).unwrap().len(), 0, "sets already built do not change");
        assert_eq!(feed.build_until(60), None);
        let at_30 = feed.set(30).unwrap()[0];
        assert!((at_30.position.x - (1.0 + 2.0 * 0.020)).abs() < 1e-12, "{at_30:?}");
        assert_eq!(at_30.velocity.x, 2.0);
        assert_eq!(feed.set(60).unwrap().len(), 1, "good until t0 + lifetime = 0.060 s");
        let expired = feed.build_until(61).expect("expired at cycle 61");
        assert_eq!((expired.id, expired.seen_at_s, expired.lifetime_s), (2, 0.010, 0.05));
        assert_eq!(feed.set(61).unwrap().len(), 0);
        assert_eq!(feed.stats().expired, 1);
    }

    #[test]
    fn on_expiry_remove_takes_the_obstacle_out_without_an_abort() {
        let mut feed = ObstacleFeed::new(&scenario("remove"), START);
        feed.offer(&input(START, &[disk(1, 1.0, 0.0, 0.01)]), START).unwrap();
        assert_eq!(feed.build_until(100), None);
        assert_eq!((feed.set(10).unwrap().len(), feed.set(11).unwrap().len()), (1, 0));
        assert_eq!(feed.stats().expired, 1);
    }

    #[test]
    fn untrustworthy_inputs_are_refused_and_counted() {
        let mut feed = ObstacleFeed::new(&scenario("abort"), START);
        let now = START + 500 * MS;
        let cases: [(ObstacleInput, &str); 6] = [
            (input(now + 2 * MS, &[disk(1, 1.0, 0.0, 0.1)]), "later than this machine's clock"),
            (input(0, &[disk(1, 1.0, 0.0, 0.1)]), "is 0"),
            (input(now - 200 * MS, &[disk(1, 1.0, 0.0, 0.1)]), "came after its lifetime"),
            (input(now, &[disk(4, 1.0, 0.0, 0.1)]), "obstacles[0].id = 4 is not one of"),
            (
                input(now, &[disk(1, 1.0, 0.0, 0.1), disk(1, 2.0, 0.0, 0.1)]),
                "obstacles[1].id = 1 is given twice",
            ),
            (input(now, &[disk(1, 1.0, 0.0, 5.0)]), "obstacles[0].lifetime_s = 5"),
        ];
        for (i, (m, says)) in cases.iter().enumerate() {
            let why = feed.offer(m, now).unwrap_err().to_string();
            assert!(why.contains(says), "case {i}: {why}");
        }
        assert_eq!(feed.stats().rejected, 6);
        assert!(feed.stats().first_rejection.as_deref().unwrap().contains("clock"));
        // A newer sighting replaces an older one; an older one does not replace a newer.
        feed.offer(&input(now, &[disk(1, 1.0, 0.0, 0.1)]), now).unwrap();
        let why = feed.offer(&input(now - MS, &[disk(1, 1.0, 0.0, 0.1)]), now).unwrap_err();
        assert_eq!(why, Rejection::OutOfOrder(0, 1));
        assert_eq!((feed.stats().accepted, feed.stats().rejected), (1, 7));
        feed.build_until(500);
        assert!(feed.set(500).unwrap().iter().all(|o| o.position.x == 1.0), "nothing refused was merged");
    }

    #[test]
    fn a_run_without_obstacle_input_refuses_every_set() {
        let mut feed = ObstacleFeed::new(&Scenario::resolve("wrap").unwrap(), START);
        assert_eq!(feed.offer(&input(START, &[disk(1, 1.0, 0.0, 0.1)]), START), Err(Rejection::NotDeclared));
        feed.build_until(0);
        assert_eq!(feed.set(0).unwrap().len(), 1, "the scenario's own disk only");
    }

    #[test]
    fn every_bad_field_is_named() {
        let now = START;
        let mut feed = ObstacleFeed::new(&scenario("abort"), START);
        let mut bad = |f: &dyn Fn(&mut InputObstacle), says: &str| {
            let mut o = disk(1, 1.0, 0.0, 0.1);
            f(&mut o);
            let why = feed.offer(&input(now, &[o]), now).unwrap_err().to_string();
            assert!(why.contains(says), "{why} should say {says}");
        };
        bad(&|o| o.position[1] = f64::NAN, "obstacles[0].position[1] = NaN");
        bad(&|o| o.velocity[0] = 1e3, "obstacles[0].velocity[0] = 1000");
        bad(&|o| o.radius = 0.0, "obstacles[0].radius = 0");
        bad(&|o| o.soi = 0.1, "obstacles[0].soi = 0.1: must be larger than the radius");
        bad(&|o| o.kind = 7, "obstacles[0].kind = 7");
        bad(&|o| o.lifetime_s = f64::INFINITY, "obstacles[0].lifetime_s = inf");
        bad(
            &|o| {
                o.kind = ObstacleKind::Box.wire();
                o.size = [1.0, f64::INFINITY, 0.0];
            },
            "obstacles[0].size[1] = inf",
        );
        let mut m = input(now, &[]);
        m.count = 9;
        assert_eq!(feed.offer(&m, now).unwrap_err().to_string(), "count = 9; at most 8");
    }

    #[test]
    fn a_recorded_input_gives_back_the_same_sets() {
        let s = scenario("abort");
        let mut feed = ObstacleFeed::new(&s, START);
        let mut replayed = Merge::new(&s);
        let mut b = ObstacleInput::default();
        b.obstacles[0] = InputObstacle {
            id: 3,
            kind: ObstacleKind::Box.wire(),
            position: [0.3, -0.7, 0.0],
            velocity: [0.1, 0.2, 0.0],
            size: [0.5, 0.25, 0.0],
            soi: 0.05,
            lifetime_s: 0.5,
            ..Default::default()
        };
        let inputs = [
            (5, input(START + 3 * MS, &[disk(1, 1.1, 0.3, 0.2)])),
            (40, {
                b.count = 1;
                b.stamp_ns = START + 41 * MS;
                b
            }),
        ];
        let mut applied = Vec::new();
        for (k, m) in inputs {
            feed.build_until(k - 1);
            let a = feed.offer(&m, m.stamp_ns).unwrap();
            // Through JSON, as run.mcap keeps it.
            applied.push(serde_json::from_str::<AppliedInput>(&serde_json::to_string(&a).unwrap()).unwrap());
        }
        feed.build_until(300);
        let mut set = ObstacleList::new();
        for k in 0..=300u64 {
            while applied.first().is_some_and(|a| a.from_cycle <= k) {
                let a = applied.remove(0);
                let mut sightings = ArrayVec::new();
                a.sightings(s.obstacle_input.as_ref(), &mut sightings).unwrap();
                replayed.apply(a.t_s, &sightings);
            }
            replayed.set_at(k as f64 * 0.001, &mut set, |_| {});
            assert_eq!(&set, feed.set(k).unwrap(), "cycle {k}");
        }
    }
}
