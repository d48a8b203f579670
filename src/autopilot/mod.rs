//! A real autopilot in the loop: ArduPilot SITL started as a child process
//! ([`sitl`]), flown as a ground station flies it ([`ground_station`]) through
//! a seeded [`flight_plan`], with sensor faults set through its SIM_
//! parameters ([`sim_fault`]), and recorded ([`record`], [`sidecar`]) as
//! training, validation and evaluation data beside the built-in simulator's;
//! the daemon's decisions on a faulty recording scored ([`fault_score`]).

pub mod demo;
pub mod fault_relay;
pub mod fault_schedule;
pub mod fault_score;
pub mod flight_plan;
pub mod ground_station;
pub mod record;
pub mod scripted_flight;
pub mod sidecar;
pub mod sim_fault;
pub mod sitl;
