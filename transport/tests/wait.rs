//! The wait primitives over real iceoryx2 events: a wake-up ends a sleep, a deadline
//! ends it too, and a poll that found its sample leaves the peer's notify without a
//! syscall until the waiter drains. Nothing here asserts how fast.

use ipc_types::{service, JointState};
use std::time::Duration;

use crate::counting_alloc::allocations;
use transport::clock::now_ns;
use transport::wait::{EventWait, Plan};
use transport::{ports, RunDomain};

struct Pair {
    domain: RunDomain,
}

impl Drop for Pair {
    fn drop(&mut self) {
        self.domain.remove_leftovers();
    }
}

/// Another thread of the run publishes state `seq` and notifies 20 ms from now.
fn publish_later(d: &RunDomain, seq: u64) -> std::thread::JoinHandle<()> {
    let run = d.run_id().to_string();
    std::thread::spawn(move || {
        let d = RunDomain::join(&run).unwrap();
        let node = d.node("notifier").unwrap();
        let out = ports::publisher(&node, &d, service::JOINT_STATE).unwrap();
        let wake = ports::notifier(&node, &d, service::CONTROLLER_WAKE).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        out.send_copy(JointState { seq, ..Default::default() }).unwrap();
        wake.notify().unwrap();
        std::thread::sleep(Duration::from_millis(200));
    })
}

#[test]
fn a_sample_and_its_notification_end_the_wait_and_a_deadline_ends_it_without() {
    let pair = Pair { domain: RunDomain::new_unique() };
    let d = &pair.domain;
    let node = d.node("waiter").unwrap();
    let states = ports::subscriber(&node, d, service::JOINT_STATE).unwrap();
    let listener = ports::listener(&node, d, service::CONTROLLER_WAKE).unwrap();
    let wait = EventWait::new(&listener);

    // Nobody publishes: the wait ends at its deadline with nothing.
    let until = now_ns() + 2_000_000;
    let got = wait
        .wait_for::<Box<dyn std::error::Error>>(Plan::polling(0), until, || Ok(states.has_samples()?))
        .unwrap();
    assert!(!got);
    assert!(now_ns() >= until);

    // Another thread publishes and notifies while this one sleeps on the event.
    let publisher = publish_later(d, 7);
    let until = now_ns() + 5_000_000_000;
    let got = wait
        .wait_for::<Box<dyn std::error::Error>>(Plan::polling(0), until, || Ok(states.has_samples()?))
        .unwrap();
    assert!(got, "the notification woke the waiter before its deadline");
    assert!(now_ns() < until);
    assert_eq!(states.receive().unwrap().unwrap().seq, 7);
    publisher.join().unwrap();
}

/// Hybrid's first sleep, to shortly before the sample is due, is on the event as well
/// as the clock: when the sample comes early, or the timer wakes late (on this VM an
/// idle core's timer is now and then milliseconds late), the peer's notification wakes
/// the waiter. Here the sample comes 20 ms into a 10 s sleep, after a cycle that found
/// its sample by polling and so left its wake-up undrained.
#[test]
fn a_notification_ends_the_sleep_before_the_poll_window() {
    let pair = Pair { domain: RunDomain::new_unique() };
    let d = &pair.domain;
    let node = d.node("waiter").unwrap();
    let states = ports::subscriber(&node, d, service::JOINT_STATE).unwrap();
    let listener = ports::listener(&node, d, service::CONTROLLER_WAKE).unwrap();
    let wait = EventWait::new(&listener);
    let out = ports::publisher(&node, d, service::JOINT_STATE).unwrap();
    let wake = ports::notifier(&node, d, service::CONTROLLER_WAKE).unwrap();

    // Cycle 1: found by polling, its notification left queued.
    out.send_copy(JointState { seq: 1, ..Default::default() }).unwrap();
    wake.notify().unwrap();
    let polled = wait
        .wait_for::<Box<dyn std::error::Error>>(Plan::polling(u64::MAX), now_ns() + 1_000_000_000, || {
            Ok(states.has_samples()?)
        })
        .unwrap();
    assert!(polled);
    assert_eq!(states.receive().unwrap().unwrap().seq, 1);
    drop((out, wake)); // the topic takes one publisher

    // Cycle 2: the plan sleeps 10 s before it would poll; the sample comes after 20 ms.
    let publisher = publish_later(d, 2);
    let start = now_ns();
    let plan = Plan {
        sleep_until_ns: Some(start + 10_000_000_000),
        poll_until_ns: start + 10_100_000_000,
        yield_cpu: false,
    };
    let got = wait
        .wait_for::<Box<dyn std::error::Error>>(plan, start + 20_000_000_000, || Ok(states.has_samples()?))
        .unwrap();
    assert!(got);
    assert!(now_ns() < start + 5_000_000_000, "slept past the notification");
    assert_eq!(states.receive().unwrap().unwrap().seq, 2);
    publisher.join().unwrap();
}

#[test]
fn an_undrained_notification_wakes_the_next_sleep_at_once_and_a_drain_clears_it() {
    let pair = Pair { domain: RunDomain::new_unique() };
    let d = &pair.domain;
    let node = d.node("both").unwrap();
    let listener = ports::listener(&node, d, service::DRIVER_WAKE).unwrap();
    let notifier = ports::notifier(&node, d, service::DRIVER_WAKE).unwrap();
    let wait = EventWait::new(&listener);

    notifier.notify().unwrap();
    // Queued and not drained: a sleep of up to 10 s returns because the fd is readable.
    let until = now_ns() + 10_000_000_000;
    wait.sleep_until(until).unwrap();
    assert!(now_ns() < until);
    // Drained: the same sleep now runs to its (short) deadline.
    wait.drain().unwrap();
    let until = now_ns() + 3_000_000;
    wait.sleep_until(until).unwrap();
    assert!(now_ns() >= until, "woke without a notification");
}

/// The waits are on the real-time path: polling, draining and sleeping on the event
/// allocate nothing once warm (a counting allocator watches this thread; iceoryx2's
/// subscriber allocates in its first few dozen polls). Only the waits are counted:
/// iceoryx2 0.10 itself allocates 48 bytes in every `loan` (an `Rc` for the sample's
/// shared state), so no publish is allocation-free.
#[test]
fn waiting_polling_and_draining_allocate_nothing() {
    let pair = Pair { domain: RunDomain::new_unique() };
    let d = &pair.domain;
    let node = d.node("both").unwrap();
    let states = ports::subscriber(&node, d, service::JOINT_STATE).unwrap();
    let out = ports::publisher(&node, d, service::JOINT_STATE).unwrap();
    let listener = ports::listener(&node, d, service::CONTROLLER_WAKE).unwrap();
    let notifier = ports::notifier(&node, d, service::CONTROLLER_WAKE).unwrap();
    let wait = EventWait::new(&listener);
    let policy = transport::wait::Policy { mode: transport::args::WaitMode::Hybrid, lockstep: false };

    let mut in_waits = 0;
    for seq in 0..400u64 {
        if seq == 200 {
            in_waits = 0; // warm from here on
        }
        out.send_copy(JointState { seq, ..Default::default() }).unwrap();
        notifier.notify().unwrap();
        let before = allocations();
        // Polled and found (no drain) ...
        let plan = policy.state(now_ns(), Some(now_ns()), 1_000_000);
        let found = wait
            .wait_for::<Box<dyn std::error::Error>>(
                Plan::polling(plan.poll_until_ns),
                now_ns() + 1_000_000,
                || Ok(states.has_samples()?),
            )
            .unwrap();
        in_waits += allocations() - before;
        assert!(found);
        assert_eq!(states.receive().unwrap().unwrap().seq, seq);
        // ... then a wait that finds nothing, drains and sleeps on the event to its end.
        let before = allocations();
        let found = wait
            .wait_for::<Box<dyn std::error::Error>>(
                Plan { sleep_until_ns: None, poll_until_ns: 0, yield_cpu: true },
                now_ns() + 50_000,
                || Ok(states.has_samples()?),
            )
            .unwrap();
        in_waits += allocations() - before;
        assert!(!found);
    }
    assert_eq!(in_waits, 0, "a wait allocated");
}
