//! Fixtures shared by the criterion benchmarks and the instruction-count example:
//! the measured workloads, set up exactly as in operation.

use firmware_arc::adaptive::{AdaptiveConfig, SelfTuning};
use firmware_arc::axis::{Axis, AxisInput, AxisLimits, CascadeGains, DEFAULT_OMEGA_V_RAD_S};
use firmware_arc::ctc::{ComputedTorque, CtcGains, JointReference};
use firmware_arc::drive::{PUMA_NOMINAL_Q_RAD, puma560_drives};
use firmware_arc::hw::CHANNELS;
use firmware_arc::hybrid::{HybridController, HybridGains, HybridTarget};
use robot_model::Puma560;

/// Four enabled, homed axes (PUMA joints 1-4) holding a reference.
pub struct CascadeFixture {
    /// The axes.
    pub axes: [Axis; CHANNELS],
    counts: [i32; CHANNELS],
}

impl Default for CascadeFixture {
    fn default() -> Self {
        Self::new()
    }
}

impl CascadeFixture {
    /// Set up.
    pub fn new() -> Self {
        let drives = puma560_drives(&Puma560::standard());
        let mut axes: [Axis; CHANNELS] = core::array::from_fn(|j| {
            Axis::new(
                drives[j],
                CascadeGains::default_for(&drives[j]),
                AxisLimits::default(),
                1e-4,
            )
        });
        for (j, a) in axes.iter_mut().enumerate() {
            a.sense(&AxisInput {
                counts: 0,
                index: false,
                potentiometer_rad: 0.0,
                home_switch: false,
            });
            let _ = a.shutdown();
            a.set_absolute(PUMA_NOMINAL_Q_RAD[j]);
            let _ = a.enable();
            let _ = a.set_target(PUMA_NOMINAL_Q_RAD[j] + 0.001, 0.01, 1.0);
        }
        CascadeFixture {
            axes,
            counts: [0; CHANNELS],
        }
    }

    /// One 4-axis loop sample (encoder processing, monitors, cascade, limits):
    /// returns the sum of the currents (to keep the work observable).
    pub fn update(&mut self) -> f64 {
        let mut sum = 0.0;
        for (c, a) in self.axes.iter_mut().enumerate() {
            // A slowly moving encoder.
            self.counts[c] = self.counts[c].wrapping_add((c as i32 & 1) + 1);
            if self.counts[c] > 100 {
                self.counts[c] = 0;
            }
            a.sense(&AxisInput {
                counts: self.counts[c],
                index: false,
                potentiometer_rad: 0.0,
                home_switch: false,
            });
            sum += a.control();
        }
        sum
    }
}

/// One axis with its self-tuning regulator.
pub struct AdaptiveFixture {
    /// The axis.
    pub axis: Axis,
    /// The regulator.
    pub st: SelfTuning,
    k: u32,
}

impl Default for AdaptiveFixture {
    fn default() -> Self {
        Self::new()
    }
}

impl AdaptiveFixture {
    /// Set up (estimate already valid, so every step redesigns).
    pub fn new() -> Self {
        let f = CascadeFixture::new();
        let axis = f.axes[1];
        let mut config =
            AdaptiveConfig::new(axis.drive.inertia_nominal_kgm2, DEFAULT_OMEGA_V_RAD_S);
        config.valid_after = 0;
        config.excitation_min = 0.0;
        config.dead_zone_rad_s = 0.0;
        config.rate_dead_band_rad_s = 0.0;
        let st = SelfTuning::new(&axis, config);
        AdaptiveFixture { axis, st, k: 0 }
    }

    /// One estimator sample (RLS update, bounds, projection) and the pole-placement
    /// redesign of the velocity loop.
    pub fn update(&mut self) -> f64 {
        self.k = self.k.wrapping_add(1);
        let phase = (self.k % 64) as f64 / 64.0;
        let v = 0.5 * (phase - 0.5);
        let u = 0.3 * (0.25 - phase).abs();
        self.st.estimate(v, u);
        self.st.apply(&mut self.axis);
        self.axis.cascade.gains.kv_nms_per_rad
    }
}

/// The six-joint computed-torque law.
pub struct CtcFixture {
    /// The controller.
    pub ctc: ComputedTorque,
    reference: JointReference,
    q: [f64; 6],
    qd: [f64; 6],
}

impl Default for CtcFixture {
    fn default() -> Self {
        Self::new()
    }
}

impl CtcFixture {
    /// Set up.
    pub fn new() -> Self {
        CtcFixture {
            ctc: ComputedTorque::new(CtcGains::bandwidth(50.0, 1.0)),
            reference: JointReference {
                q_rad: PUMA_NOMINAL_Q_RAD,
                qd_rad_s: [0.3, -0.2, 0.25, 0.5, -0.4, 0.6],
                qdd_rad_s2: [1.0, -2.0, 1.5, 3.0, -2.5, 2.0],
            },
            q: PUMA_NOMINAL_Q_RAD,
            qd: [0.29, -0.21, 0.26, 0.49, -0.41, 0.61],
        }
    }

    /// One computed-torque evaluation for all six joints.
    pub fn update(&mut self) -> f64 {
        self.q[0] += 1e-6;
        let tau = self.ctc.torque_nm(&self.q, &self.qd, &self.reference);
        tau.iter().sum()
    }
}

/// The hybrid position/force law, z force controlled while pressing, x and y and
/// the orientation position controlled along a moving reference.
pub struct HybridFixture {
    /// The controller.
    pub hybrid: HybridController,
    target: HybridTarget,
    q: [f64; 6],
    qd: [f64; 6],
}

impl Default for HybridFixture {
    fn default() -> Self {
        Self::new()
    }
}

impl HybridFixture {
    /// Set up (already in force control, so no switch is measured).
    pub fn new() -> Self {
        let arm = Puma560::standard();
        let pose = arm.fk(&PUMA_NOMINAL_Q_RAD);
        let target = HybridTarget {
            pos_base_m: [pose.pos_m[0], pose.pos_m[1], pose.pos_m[2]],
            vel_base_m_s: [0.05, 0.0, 0.0],
            acc_base_m_s2: [0.1, 0.0, 0.0],
            rot_base: pose.rot,
            ang_vel_base_rad_s: [0.0, 0.0, 0.1],
            ang_acc_base_rad_s2: [0.0; 3],
            force_base_n: [0.0, 0.0, -20.0],
            force_axes: [false, false, true],
        };
        let mut f = HybridFixture {
            hybrid: HybridController::new(HybridGains::default()),
            target,
            q: PUMA_NOMINAL_Q_RAD,
            qd: [0.01, -0.02, 0.01, 0.0, 0.0, 0.0],
        };
        f.update();
        f
    }

    /// One evaluation of the law (forward kinematics, Jacobian and its LU, one RNE
    /// pass, friction) for all six joints.
    pub fn update(&mut self) -> f64 {
        self.q[0] += 1e-6;
        let tau = self.hybrid.torque_nm(
            &self.q,
            &self.qd,
            &self.target,
            &[0.0, 0.0, 19.5],
            1e-3,
            true,
        );
        tau.iter().sum()
    }
}
