//! Shared helpers of the integration tests.
#![allow(dead_code)]

use firmware_arc::axis::{AntiWindup, Axis, AxisInput, AxisLimits, CascadeGains};
use firmware_arc::hw::{CurrentOutput, EncoderInput, IndexSensor};
use firmware_arc::plant::{AxisBoardSim, AxisPlant, AxisPlantParams};
use robot_model::Puma560;

/// Axis loop period, microseconds (10 kHz).
pub const LOOP_US: u64 = 100;

/// One PUMA joint on the single-axis plant plus its axis controller, homed at `q0`.
pub struct AxisRig {
    pub sim: AxisBoardSim,
    pub axis: Axis,
    pub now_us: u64,
}

impl AxisRig {
    pub fn new(joint: usize, q0: f64, anti_windup: AntiWindup) -> Self {
        let arm = Puma560::standard();
        let params = AxisPlantParams::puma560(&arm, joint);
        let plant = AxisPlant::new(params, q0);
        let sim = AxisBoardSim::new([plant; 4], 20);
        let mut gains = CascadeGains::default_for(&params.drive);
        gains.anti_windup = anti_windup;
        let mut axis = Axis::new(
            params.drive,
            gains,
            AxisLimits::default(),
            LOOP_US as f64 * 1e-6,
        );
        let mut rig = AxisRig {
            sim,
            axis,
            now_us: 0,
        };
        rig.tick();
        rig.axis.shutdown().unwrap();
        rig.axis.set_absolute(q0);
        rig.axis.enable().unwrap();
        axis = rig.axis;
        rig.axis = axis;
        rig
    }

    pub fn input(&self) -> AxisInput {
        AxisInput {
            counts: self.sim.counts(0),
            index: self.sim.index_pulse(0),
            potentiometer_rad: self.sim.potentiometer_rad(0),
        }
    }

    /// One loop period: latch, sense, control, output.
    pub fn tick(&mut self) {
        self.now_us += LOOP_US;
        self.sim.latch(self.now_us);
        let input = self.input();
        self.axis.sense(&input);
        let i = self.axis.control();
        self.sim.set_current_a(0, i);
    }

    pub fn q(&self) -> f64 {
        self.sim.axes[0].q_rad
    }
}

/// Overshoot (fraction of the step), 2 % settling time (s) and final error (rad) of
/// a step response `y` sampled every `dt`, from `y0` to `y1`.
pub fn step_figures(y: &[f64], dt: f64, y0: f64, y1: f64) -> (f64, f64, f64) {
    let h = y1 - y0;
    let peak = y.iter().map(|v| (v - y0) / h).fold(f64::MIN, f64::max);
    let overshoot = (peak - 1.0).max(0.0);
    let band = 0.02 * h.abs();
    let last_out = y
        .iter()
        .rposition(|v| (v - y1).abs() > band)
        .map_or(0, |i| i + 1);
    let settling = last_out as f64 * dt;
    let final_err = (y[y.len() - 1] - y1).abs();
    (overshoot, settling, final_err)
}

pub fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}
