//! The shell's ports and wake-ups between two threads, each with its own node (the
//! same iceoryx2 code paths as between processes): nothing lost, order kept, the
//! waiting side blocks until notified, and the ack announces what to take.

use std::thread;

use iceoryx2::prelude::ZeroCopySend;

use updraft_interfaces::{PlantTruth, Topic, TopicCounts};
use updraft_runtime::{Bus, ComponentId, EventLoop, Flow, wake_id};

// Every node here uses `Bus::open_sibling`: the tests share one process, and a
// dead-node cleanup would take the other tests' nodes for dead (see its docs).
fn unique_bus(tag: &str) -> String {
    format!("rt-{tag}-{}", std::process::id())
}

#[test]
fn five_hundred_ticks_arrive_in_order_with_their_acks() {
    // Within one subscriber buffer: this test has no flow control (in the bench the
    // lockstep barrier provides it), so more would overwrite the oldest.
    const N: u64 = 500;
    let bus = unique_bus("order");
    // The consumer's ports must exist before the producer publishes (as in the
    // bench, where the plant waits for every ack publisher).
    let cbus = Bus::open_sibling(&bus, "consumer").unwrap();
    let mut truth_in = cbus.subscriber::<PlantTruth>(Topic::PlantTruth).unwrap();
    let mut acks_in = cbus.ack_subscriber(ComponentId::SimPlant).unwrap();
    let wake = cbus.wake_listener("consumer").unwrap();

    let pbus_name = bus.clone();
    // iceoryx2 delivers a publisher's samples to a subscriber that connected while the
    // publisher lived: keep the producer's ports until the consumer is done (in the
    // bench, every process stays until the plant's final ack).
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let producer = thread::spawn(move || {
        let pbus = Bus::open_sibling(&pbus_name, "producer").unwrap();
        let out = pbus.publisher::<PlantTruth>(Topic::PlantTruth).unwrap();
        let mut ack = pbus.ack_publisher(ComponentId::SimPlant).unwrap();
        let waker = pbus.waker("consumer").unwrap();
        for k in 0..N {
            let mut t = PlantTruth::default();
            t.header.tick = k;
            t.header.seq = k;
            t.airspeed_mps = k as f64 * 0.5;
            let mut published = TopicCounts::default();
            out.send(&t, &mut published).unwrap();
            ack.send(k, k * 20_000_000, published, 0).unwrap();
            // Batches of 10 ticks per wake-up.
            if k % 10 == 9 {
                waker.notify(wake_id::DATA).unwrap();
            }
        }
        waker.notify(wake_id::DATA).unwrap();
        let _ = done_rx.recv();
    });

    let mut seen = 0u64;
    let mut wakeups = 0u64;
    let ev = EventLoop::new(wake);
    ev.run(|_| {
        wakeups += 1;
        let mut acks = Vec::new();
        acks_in.drain(|a| acks.push(a)).unwrap();
        truth_in.drain().unwrap();
        for a in acks {
            assert_eq!(a.header.tick, seen);
            let n = a.published[Topic::PlantTruth];
            assert_eq!(n, 1);
            let t = truth_in.take(n).unwrap().unwrap();
            assert_eq!(t.header.tick, seen);
            assert_eq!(t.airspeed_mps, seen as f64 * 0.5);
            seen += 1;
        }
        Ok(if seen == N { Flow::Done } else { Flow::Wait })
    })
    .unwrap();
    done_tx.send(()).unwrap();
    producer.join().unwrap();
    assert_eq!(seen, N);
    // Woken per batch, not per message (plus the start call).
    assert!(wakeups <= N / 10 + 2, "{wakeups} wake-ups");
}

#[test]
fn an_ack_publisher_marks_its_process_connected() {
    let bus = unique_bus("ready");
    let a = Bus::open_sibling(&bus, "a").unwrap();
    let watch = a.ack_subscriber(ComponentId::ThermalEstimator).unwrap();
    assert!(!watch.is_connected());
    let b = Bus::open_sibling(&bus, "b").unwrap();
    let ack = b.ack_publisher(ComponentId::ThermalEstimator).unwrap();
    assert!(watch.is_connected());
    drop(ack);
    assert!(!watch.is_connected());
}

#[test]
fn bad_bus_names_are_refused() {
    assert!(Bus::open("a/b", "x").is_err());
    assert!(Bus::open("", "x").is_err());
}

/// A payload with `PlantTruth`'s exact layout (size and alignment) but the next interface
/// version in its type name, as a process built from a newer `interfaces` would have.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("updraft.PlantTruth.v3")]
#[repr(C)]
struct PlantTruthV3(PlantTruth);

#[test]
fn a_peer_with_another_interface_version_is_refused() {
    let bus = unique_bus("version");
    let a = Bus::open_sibling(&bus, "new").unwrap();
    let _out = a.publisher::<PlantTruth>(Topic::PlantTruth).unwrap();
    let b = Bus::open_sibling(&bus, "old").unwrap();
    // Same size and alignment, other type name: iceoryx2 refuses the service.
    let err = b.subscriber::<PlantTruthV3>(Topic::PlantTruth).err();
    assert!(
        err.is_some(),
        "a v3 subscriber must not attach to a v2 topic"
    );
    let msg = err.unwrap().to_string();
    assert!(
        msg.contains("plant/truth"),
        "the error names the topic: {msg}"
    );
    // The matching version still attaches.
    assert!(b.subscriber::<PlantTruth>(Topic::PlantTruth).is_ok());
}

#[test]
fn a_waker_reaches_the_listener_of_a_restarted_process() {
    let bus = unique_bus("rewake");
    let waker_bus = Bus::open_sibling(&bus, "waker").unwrap();
    let w = waker_bus.waker("target").unwrap();
    // No process there yet: nothing reached, and no error.
    w.notify(wake_id::DATA).unwrap();
    assert!(!w.reached_last());
    let first = Bus::open_sibling(&bus, "target").unwrap();
    let listener = first.wake_listener("target").unwrap();
    w.notify(wake_id::DATA).unwrap();
    assert!(w.reached_last());
    // The process goes away and a new one takes its place.
    drop(listener);
    drop(first);
    w.notify(wake_id::DATA).unwrap();
    assert!(!w.reached_last());
    let second = Bus::open_sibling(&bus, "target").unwrap();
    let _listener = second.wake_listener("target").unwrap();
    w.notify(wake_id::DATA).unwrap();
    assert!(
        w.reached_last(),
        "the waker reaches the new process's listener"
    );
}
