//! `supervisor start --live`: a WebSocket client speaking the Foxglove protocol
//! (`foxglove.sdk.v1`, as the Foxglove app does) connects while a realtime run goes,
//! receives the channel advertisements, subscribes to every channel and receives more
//! than a second of the run's messages, decoded with the advertised schemas' types.

use crate::common::*;
use foxglove::schemas::JointStates;
use foxglove::Decode;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// The address the supervisor says it serves on, from its stderr, and the lines before.
fn live_addr(lines: &mut impl Iterator<Item = String>) -> (String, String) {
    let mut before = String::new();
    for line in lines {
        if let Some(addr) = line.strip_prefix("supervisor: live view on ws://") {
            return (addr.trim().to_string(), before);
        }
        before += &line;
        before.push('\n');
    }
    panic!("the supervisor never said where it serves:\n{before}");
}

fn connect(addr: &str) -> WebSocket<TcpStream> {
    let mut request = format!("ws://{addr}").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let stream = TcpStream::connect(addr).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let (ws, response) = tungstenite::client(request, stream).unwrap();
    assert_eq!(response.headers()["sec-websocket-protocol"], "foxglove.sdk.v1");
    ws
}

/// What a client saw of one live run: messages' log times by topic, the last joint
/// positions; and the supervisor's output.
struct Watched {
    by_topic: BTreeMap<String, Vec<u64>>,
    last_positions: Vec<f64>,
    output: std::process::Output,
}

#[test]
fn a_foxglove_client_receives_the_advertised_channels_of_a_live_run() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("moving-obstacle", 3.0, tmp.path());
    let w = watch_a_live_run(&scenario, "moving-obstacle");
    let err = stderr(&w.output);
    assert!(w.output.status.success(), "{err}");
    let states = &w.by_topic["/joint_states"];
    let span_s = (states.last().unwrap() - states[0]) as f64 / 1e9;
    assert!(span_s >= 1.0, "{span_s} s of joint states");
    assert!(states.windows(2).all(|w| w[1] > w[0]), "in order");
    assert!(w.by_topic["/scene"].len() >= 50, "{} scenes", w.by_topic["/scene"].len());
    assert!(w.by_topic.contains_key("/summary"), "the summary came live too: {:?}", w.by_topic.keys());
    assert_eq!(w.last_positions.len(), 4);
    let note = err.lines().find(|l| l.contains("messages sent")).expect("the live view's note");
    assert!(note.contains("0 cycles dropped"), "{note}");
}

/// A spatial arm's run (docs/architecture.md, "Spatial arms") is served live too: its
/// seven joints, its 3-D scene, its summary.
#[test]
fn a_foxglove_client_watches_a_spatial_run_live() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("panda-sweep", 3.0, tmp.path());
    let w = watch_a_live_run(&scenario, "panda-sweep");
    assert!(w.output.status.success(), "{}", stderr(&w.output));
    assert_eq!(
        w.last_positions.len(),
        7,
        "the Panda's joints: {:?}",
        w.by_topic.iter().map(|(k, v)| (k, v.len())).collect::<Vec<_>>()
    );
    assert!(w.by_topic["/scene"].len() >= 50, "{} scenes", w.by_topic["/scene"].len());
    assert!(w.by_topic.contains_key("/summary"), "{:?}", w.by_topic.keys());
}

/// Runs `scenario` (named `name`) in realtime with `--live` and watches it as a
/// Foxglove client would, to its end.
fn watch_a_live_run(scenario: &std::path::Path, name: &str) -> Watched {
    let dir = scenario.with_extension("run");
    let mut child = spawn_start(
        &[
            &[scenario.to_str().unwrap(), "--mode", "realtime", "--live", "127.0.0.1:0"][..],
            &LOOSEST_TOLERANCE,
        ]
        .concat(),
        &dir,
    );
    let mut err_lines = BufReader::new(child.stderr.take().unwrap()).lines().map_while(Result::ok);
    let (addr, before) = live_addr(&mut err_lines);
    // The rest of stderr is kept for the end, read on a thread so the pipe never fills.
    let rest = std::thread::spawn(move || before + &err_lines.collect::<Vec<_>>().join("\n"));

    let mut ws = connect(&addr);
    let mut channels: BTreeMap<u64, (String, String)> = BTreeMap::new();
    let mut server_info = None;
    let started = Instant::now();
    // serverInfo first, then the advertisements.
    while channels.len() < 6 {
        assert!(started.elapsed() < Duration::from_secs(10), "advertised only {channels:?}");
        let Message::Text(text) = ws.read().unwrap() else { continue };
        let m: Value = serde_json::from_str(&text).unwrap();
        match m["op"].as_str() {
            Some("serverInfo") => server_info = Some(m),
            Some("advertise") => {
                for c in m["channels"].as_array().unwrap() {
                    let entry = (
                        c["topic"].as_str().unwrap().to_string(),
                        c["schemaName"].as_str().unwrap().to_string(),
                    );
                    channels.insert(c["id"].as_u64().unwrap(), entry);
                }
            }
            _ => {}
        }
    }
    assert!(server_info.unwrap()["name"].as_str().unwrap().contains(name));
    let topics: Vec<(&str, &str)> = channels.values().map(|(t, s)| (t.as_str(), s.as_str())).collect();
    for want in [
        ("/joint_states", "foxglove.JointStates"),
        ("/scene", "foxglove.SceneUpdate"),
        ("/control_state", "controlstate.ControlState"),
    ] {
        assert!(topics.contains(&want), "{want:?} not in {topics:?}");
    }
    let subscriptions: Vec<Value> =
        channels.keys().enumerate().map(|(i, id)| json!({"id": i as u64 + 1, "channelId": id})).collect();
    ws.send(Message::text(json!({"op": "subscribe", "subscriptions": subscriptions}).to_string())).unwrap();
    let topic_of = |sub: u32| &channels.values().nth(sub as usize - 1).unwrap().0;

    // Binary message data: op 1, u32 subscription id, u64 log time, payload.
    let mut by_topic: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    let mut last_positions = Vec::new();
    loop {
        let m = match ws.read() {
            Ok(m) => m,
            // The run is over and the server closed.
            Err(_) => break,
        };
        let Message::Binary(b) = m else { continue };
        assert_eq!(b[0], 1, "message data");
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
        let topic = topic_of(sub).clone();
        if topic == "/joint_states" {
            let js = JointStates::decode(&b[13..]).expect("a foxglove.JointStates");
            last_positions = js.joints.iter().map(|j| j.position.unwrap()).collect();
        }
        by_topic.entry(topic).or_default().push(log_time);
    }
    let mut output = child.wait_with_output().unwrap();
    output.stderr = rest.join().unwrap().into_bytes();
    Watched { by_topic, last_positions, output }
}

/// An address already taken is refused before the run starts, with nothing written.
#[test]
fn a_live_address_in_use_is_refused_and_nothing_is_written() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let o = start(&["wrap", "--mode", "in-process", "--live", &addr], &dir);
    assert!(!o.status.success());
    assert!(stderr(&o).contains(&format!("live view: cannot serve on {addr}")), "{}", stderr(&o));
    assert!(!dir.exists(), "nothing written");
}
