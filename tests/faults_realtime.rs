//! Realtime faults: an estimator that cannot keep up (a scenario `scenario check`
//! accepts: a million particles at 50 Hz) makes the run fail, naming the component
//! that fell behind and by how much (each component's lag in the summary);
//! an estimator stalled for a while (SIGSTOP, then SIGCONT) does not stop the
//! guidance commands the plant flies on (`guidance.target = truth`, the default).

mod common;

use common::{Bench, bus, scratch, signal};
use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{Health, topics};

fn scenario(name: &str, text: &str) -> std::path::PathBuf {
    let p = scratch(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn an_overloaded_estimator_fails_the_run_and_is_named() {
    let sc = scenario(
        "overload.toml",
        "[filter]\nparticles = 1000000\nupdate_hz = 50\n",
    );
    let out = scratch("overload.mcap");
    let b = Bench::start(&[
        "run",
        "--scenario",
        sc.to_str().unwrap(),
        "--clock",
        "realtime",
        "--duration",
        "3",
        "--bus",
        &bus("overload"),
        "--out",
        out.to_str().unwrap(),
    ]);
    let (status, _, stderr) = b.finish();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("error: thermal-estimator fell behind: it acknowledged a tick"),
        "{stderr}"
    );
    assert!(
        stderr.contains("plant ticks had every answer in time"),
        "{stderr}"
    );
    assert!(stderr.contains("tick start to ack (p50)"), "{stderr}");
    // The file is complete; guidance (target = truth) kept commanding every tick.
    let log = FlightLog::open(&out).unwrap();
    assert!(log.is_complete());
    let ticks = log.topic_count(topics::PLANT_TRUTH);
    assert!(log.topic_count(topics::GUIDANCE_COMMAND) * 100 >= ticks * 95);
}

#[test]
fn a_stalled_estimator_does_not_stop_guidance_with_target_truth() {
    let out = scratch("stall.mcap");
    // The stall makes ticks late (the estimator's answers are part of a tick): not
    // what this test is about, so the on-time threshold is off.
    let sc = scenario("stall.toml", "[clock]\nmin_on_time_fraction = 0.0\n");
    let b = Bench::start(&[
        "run",
        "--scenario",
        sc.to_str().unwrap(),
        "--clock",
        "realtime",
        "--duration",
        "5",
        "--bus",
        &bus("stall"),
        "--out",
        out.to_str().unwrap(),
    ]);
    b.wait_for_line("components connected");
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let est = b.component_pid("thermal-estimator");
    signal(est, "STOP");
    std::thread::sleep(std::time::Duration::from_millis(2000));
    signal(est, "CONT");
    let (status, _, stderr) = b.finish();
    let log = FlightLog::open(&out).unwrap();
    let ticks = log.topic_count(topics::PLANT_TRUTH);
    let commands = log.topic_count(topics::GUIDANCE_COMMAND);
    // Two of the five seconds without the estimator: a guidance gated on it would
    // leave ~40 % of the ticks without a command.
    assert!(
        commands * 100 >= ticks * 95,
        "{commands} commands for {ticks} ticks\n{stderr}"
    );
    let plant = log
        .messages::<Health>()
        .filter_map(Result::ok)
        .filter(|h| h.msg.component == updraft_runtime::ComponentId::SimPlant.code())
        .last()
        .unwrap()
        .msg;
    assert!(
        plant.missing_inputs * 20 <= plant.ticks_handled,
        "{plant:?}\n{stderr}"
    );
    assert_eq!(status.code(), Some(0), "{stderr}");
}
