//! `remote-obstacles --run RUN --connect ENDPOINT --disk ID X Y R SOI [--velocity ID VX VY]...`:
//! the remote end of a bridged run's obstacle input, what a perception process on another
//! machine would do. Puts one `ccs::v2::ObstacleInput` (its wire bytes) on
//! `ccs/<run>/obstacle_input` every 1/rate s, each obstacle moved on at its velocity from
//! where the command line puts it; ends after `--duration` (default 10 s).

use anyhow::{bail, Result};
use bridge::{key, session, wait_for_peer, CONNECT_TIMEOUT, DEFAULT_ENDPOINT};
use clap::Parser;
use ipc_types::{service, InputObstacle, ObstacleInput, ObstacleKind, MAX_OBSTACLES};
use std::time::{Duration, Instant};
use transport::clock::now_ns;
use transport::validate::as_bytes;
use zenoh::Wait;

#[derive(Parser)]
#[command(about = "Publish obstacles into a bridged run from another machine, over Zenoh")]
struct Args {
    #[arg(long)]
    run: String,
    /// The bridge's endpoint (default tcp/127.0.0.1:7447).
    #[arg(long, default_value = DEFAULT_ENDPOINT)]
    connect: Vec<String>,
    /// A disk: id, centre x y (m), radius, SOI radius (m).
    #[arg(long, num_args = 5, allow_negative_numbers = true, value_names = ["ID", "X", "Y", "RADIUS", "SOI"])]
    disk: Vec<f64>,
    /// A box: id, lower-left corner x y, sides w h, boundary layer (m).
    #[arg(long = "box", num_args = 6, allow_negative_numbers = true, value_names = ["ID", "X", "Y", "W", "H", "LAYER"])]
    boxes: Vec<f64>,
    /// Obstacle ID moves at (VX, VY) m/s.
    #[arg(long, num_args = 3, allow_negative_numbers = true, value_names = ["ID", "VX", "VY"])]
    velocity: Vec<f64>,
    /// Sets per second.
    #[arg(long, default_value_t = 50.0)]
    rate: f64,
    /// Each sighting is good this long, s.
    #[arg(long, default_value_t = 0.1)]
    lifetime: f64,
    /// Seconds to publish for.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
}

fn obstacles(args: &Args) -> Result<Vec<InputObstacle>> {
    let id = |v: f64| -> Result<u32> {
        if v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0 {
            Ok(v as u32)
        } else {
            bail!("{v} is not an obstacle id")
        }
    };
    let mut out = Vec::new();
    for d in args.disk.chunks_exact(5) {
        out.push(InputObstacle {
            id: id(d[0])?,
            kind: ObstacleKind::Disk.wire(),
            position: [d[1], d[2], 0.0],
            radius: d[3],
            soi: d[4],
            lifetime_s: args.lifetime,
            ..Default::default()
        });
    }
    for b in args.boxes.chunks_exact(6) {
        out.push(InputObstacle {
            id: id(b[0])?,
            kind: ObstacleKind::Box.wire(),
            position: [b[1], b[2], 0.0],
            size: [b[3], b[4], 0.0],
            soi: b[5],
            lifetime_s: args.lifetime,
            ..Default::default()
        });
    }
    for v in args.velocity.chunks_exact(3) {
        let which = id(v[0])?;
        let Some(o) = out.iter_mut().find(|o| o.id == which) else {
            bail!("--velocity for id {which}, which is neither a --disk nor a --box")
        };
        o.velocity = [v[1], v[2], 0.0];
    }
    if out.is_empty() || out.len() > MAX_OBSTACLES {
        bail!("give 1 to {MAX_OBSTACLES} obstacles (--disk, --box), not {}", out.len());
    }
    Ok(out)
}

fn main() -> Result<()> {
    let args = Args::parse();
    let start = obstacles(&args)?;
    if !(args.rate > 0.0 && args.rate <= 1000.0 && args.duration.is_finite() && args.duration >= 0.0) {
        bail!("--rate must be in (0, 1000] and --duration a number of seconds");
    }
    let z = session(&[], &args.connect)?;
    if !wait_for_peer(&z, CONNECT_TIMEOUT) {
        bail!("no bridge reached at {} within {CONNECT_TIMEOUT:?}", args.connect.join(", "));
    }
    let to = key(&args.run, service::OBSTACLE_INPUT.name);
    let publisher = z.declare_publisher(&to).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    eprintln!("remote-obstacles: {} obstacles at {} Hz on {to}", start.len(), args.rate);
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let (t0, until) = (Instant::now(), Instant::now() + Duration::from_secs_f64(args.duration));
    let mut m = ObstacleInput { count: start.len() as u32, ..Default::default() };
    let mut next = t0;
    while next < until {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
            continue;
        }
        next += period;
        let dt = (now - t0).as_secs_f64();
        for (slot, o) in m.obstacles.iter_mut().zip(&start) {
            *slot = InputObstacle {
                position: core::array::from_fn(|k| o.position[k] + o.velocity[k] * dt),
                ..*o
            };
        }
        m.seq += 1;
        m.stamp_ns = now_ns();
        publisher.put(as_bytes(&m)).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    }
    eprintln!("remote-obstacles: sent {} sets", m.seq);
    Ok(())
}
