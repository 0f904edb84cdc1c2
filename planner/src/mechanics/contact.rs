//! Contact kinematics (Montana 1988) of a spherical fingertip on the object.
//!
//! A contact is a point on the object's surface and one on the fingertip's, in the
//! charts of [`crate::geometry::chart`]; it does not roll across a sharp edge: the
//! integrator stops at the edge and reports [`ContactEvent::SharpEdge`].
//!
//! Relative motion of the finger with respect to the object, expressed in the object's
//! contact frame: `v = (vx, vy, 0)` the velocity of the finger's material point at the
//! contact, `w = (wx, wy, wz)` its angular velocity. With `psi` the angle of the finger
//! frame (its x axis is `cos psi x_o - sin psi y_o`, its z axis `-n_o`), `R_psi =
//! [[c, -s], [-s, -c]]`, `Kf~ = R_psi K_f R_psi`:
//!
//! ```text
//! a      = (K_o + Kf~)^-1 ( (wy, -wx) + Kf~ (vx, vy) )   object contact velocity (frame)
//! b      = a - (vx, vy)                                   finger contact velocity (object frame)
//! du_o   = E_o^-1 a,   du_f = E_f^-1 R_psi b
//! dpsi   = T_o a - wz + T_f R_psi b
//! ```
//!
//! This is Montana's system (MLS 1994, eq. 5.23) with the twist taken as finger relative
//! to object (so the signs of `w` differ from MLS, which uses object relative to finger).
//! Integrated by fixed-step classical RK4 (`steps` per interval), re-charting after each
//! step. Rolling: `v = 0, wz = 0`; pure sliding: `w = 0`; spin: only `wz`.
//!
//! **Motion frame.** The chart frames rotate along a path (torsion) and jump when the
//! chart changes, so a twist held constant in them would depend on the chart. The twist
//! of an interval is therefore given in the object contact frame *at the start of the
//! interval* and carried along the contact path by parallel transport: the motion frame
//! is the chart frame rotated by an angle `phi` about `n`, `dphi = -T_o a`, `phi(0) = 0`.
//! A constant sliding velocity thus moves the contact along a geodesic of the object
//! (a great circle on a sphere), whatever the chart.

use crate::geometry::{Geom, Mat2, Mat3, Patch, Shape, SurfaceCoord, Vec2, Vec3};

/// Relative motion of a fingertip over the object during one interval: the quantized
/// values of the paper's velocity matrix V (object contact frame; m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RelativeMotion {
    /// No relative motion (stationary contact).
    None,
    /// Rolling about the contact-frame x axis, rad/s.
    RollX(f64),
    /// Rolling about the contact-frame y axis, rad/s.
    RollY(f64),
    /// Pure sliding along the contact-frame x axis, m/s.
    SlideX(f64),
    /// Pure sliding along the contact-frame y axis, m/s.
    SlideY(f64),
    /// Spin about the normal, rad/s.
    Spin(f64),
    /// General twist: `v = (vx, vy)` m/s, `w = (wx, wy, wz)` rad/s.
    Twist {
        /// Tangential velocity of the finger point at the contact, m/s.
        v: [f64; 2],
        /// Angular velocity, rad/s.
        w: [f64; 3],
    },
}

impl RelativeMotion {
    /// The paper's quantized set `{0, +-vx, +-vy, +-wx, +-wy}` by index 0..9 (and spin
    /// `+-wz` as 9, 10); `None` for other indices.
    pub fn quantized(index: usize, v_max_m_s: f64, w_max_rad_s: f64) -> Option<Self> {
        Some(match index {
            0 => Self::None,
            1 => Self::SlideX(v_max_m_s),
            2 => Self::SlideX(-v_max_m_s),
            3 => Self::SlideY(v_max_m_s),
            4 => Self::SlideY(-v_max_m_s),
            5 => Self::RollX(w_max_rad_s),
            6 => Self::RollX(-w_max_rad_s),
            7 => Self::RollY(w_max_rad_s),
            8 => Self::RollY(-w_max_rad_s),
            9 => Self::Spin(w_max_rad_s),
            10 => Self::Spin(-w_max_rad_s),
            _ => return None,
        })
    }

    /// `(v, w)` in the object contact frame.
    pub fn twist(&self) -> ([f64; 2], [f64; 3]) {
        match *self {
            Self::None => ([0.0; 2], [0.0; 3]),
            Self::RollX(w) => ([0.0; 2], [w, 0.0, 0.0]),
            Self::RollY(w) => ([0.0; 2], [0.0, w, 0.0]),
            Self::SlideX(v) => ([v, 0.0], [0.0; 3]),
            Self::SlideY(v) => ([0.0, v], [0.0; 3]),
            Self::Spin(w) => ([0.0; 2], [0.0, 0.0, w]),
            Self::Twist { v, w } => (v, w),
        }
    }

    /// True if the finger slides (nonzero tangential velocity).
    pub fn is_sliding(&self) -> bool {
        let (v, _) = self.twist();
        v[0] != 0.0 || v[1] != 0.0
    }

    /// What the contact does: slides (any tangential velocity), rolls (a tangential
    /// angular velocity), spins (about the normal only) or rests.
    pub fn kind(&self) -> MotionKind {
        let (v, w) = self.twist();
        if v[0] != 0.0 || v[1] != 0.0 {
            MotionKind::Sliding
        } else if w[0] != 0.0 || w[1] != 0.0 {
            MotionKind::Rolling
        } else if w[2] != 0.0 {
            MotionKind::Spinning
        } else {
            MotionKind::Resting
        }
    }
}

/// The kind of a contact's relative motion ([`RelativeMotion::kind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionKind {
    /// No relative motion.
    Resting,
    /// Rolling without slip.
    Rolling,
    /// Spinning about the normal.
    Spinning,
    /// Sliding (the fingertip orientation is free).
    Sliding,
}

/// State of one contact: coordinates on the object and on the fingertip, and the angle
/// psi between the contact frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactState {
    /// Contact point on the object.
    pub obj: SurfaceCoord,
    /// Contact point on the fingertip sphere (fingertip frame, origin at its centre).
    pub tip: SurfaceCoord,
    /// Angle psi, rad: finger frame x axis = `cos psi x_o - sin psi y_o`.
    pub psi_rad: f64,
}

/// Something that happened during an integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactEvent {
    /// The contact reached a sharp edge at time `t_s` (from the interval start) and was
    /// stopped there; the rest of the interval was not integrated.
    SharpEdge {
        /// Time at which the edge was reached, s.
        t_s: f64,
    },
}

/// Contact kinematics of a spherical fingertip of radius `tip_radius_m` on `object`.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactKinematics {
    /// Object shape (object frame).
    pub object: Shape,
    /// Fingertip sphere.
    pub tip: Shape,
    /// Fingertip radius, m.
    pub tip_radius_m: f64,
}

/// Result of one integrated interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Integration {
    /// Final contact state.
    pub state: ContactState,
    /// Event that stopped the integration early, if any.
    pub event: Option<ContactEvent>,
}

impl ContactKinematics {
    /// Kinematics of a fingertip of radius `tip_radius_m` on `object`.
    pub fn new(object: Shape, tip_radius_m: f64) -> Self {
        Self {
            object,
            tip: Shape::Sphere {
                radius_m: tip_radius_m,
            },
            tip_radius_m,
        }
    }

    /// Initial contact at the object surface point `point_object_m` (projected onto the
    /// surface). The fingertip touches with its point opposite the object normal in a
    /// fingertip frame aligned with the object frame, so psi follows from the frames.
    pub fn initial_state(&self, point_object_m: &Vec3) -> ContactState {
        let obj = self.object.locate(point_object_m);
        let g = self.object.geom(&obj);
        let tip = self.tip.locate(&(-g.n * self.tip_radius_m));
        let gf = self.tip.geom(&tip);
        // Finger frame = object frame orientation: x_f in object coords is gf.x.
        let psi = (-(gf.x.dot(&g.y))).atan2(gf.x.dot(&g.x));
        ContactState {
            obj,
            tip,
            psi_rad: psi,
        }
    }

    /// Contact frame on the object (point, x, y, outward normal; object frame).
    pub fn frame(&self, s: &ContactState) -> Geom {
        self.object.geom(&s.obj)
    }

    /// Fingertip centre in the object frame: contact point + outward normal * radius.
    pub fn tip_centre(&self, s: &ContactState) -> Vec3 {
        let g = self.frame(s);
        g.p + g.n * self.tip_radius_m
    }

    /// Orientation of the fingertip frame in the object frame (the fingertip frame is
    /// the one whose surface coordinates are `s.tip`).
    pub fn tip_rotation(&self, s: &ContactState) -> Mat3 {
        let go = self.frame(s);
        let gf = self.tip.geom(&s.tip);
        let (sp, cp) = s.psi_rad.sin_cos();
        let xf_o = go.x * cp - go.y * sp;
        let yf_o = -go.x * sp - go.y * cp;
        let a = Mat3::from_columns(&[xf_o, yf_o, -go.n]);
        let b = Mat3::from_columns(&[gf.x, gf.y, gf.n]);
        a * b.transpose()
    }

    /// Time derivative of `(uv_o, uv_f, psi, phi)` for a fixed pair of charts; `phi` is
    /// the angle of the motion frame from the chart's contact frame.
    fn deriv(&self, po: &Patch, pf: &Patch, x: &[f64; 6], v: &[f64; 2], w: &[f64; 3]) -> [f64; 6] {
        let go = po.geom(&Vec2::new(x[0], x[1]));
        let gf = pf.geom(&Vec2::new(x[2], x[3]));
        let (s, c) = x[4].sin_cos();
        let (sm, cm) = x[5].sin_cos();
        let rm = Mat2::new(cm, -sm, sm, cm);
        let vt = rm * Vec2::new(v[0], v[1]);
        let wt = rm * Vec2::new(w[0], w[1]);
        let rpsi = Mat2::new(c, -s, -s, -c);
        let kf = rpsi * gf.k * rpsi;
        let rhs = Vec2::new(wt.y, -wt.x) + kf * vt;
        let kinv = (go.k + kf).try_inverse().unwrap_or_else(Mat2::zeros);
        let a = kinv * rhs;
        let b = a - vt;
        let bf = rpsi * b;
        let duo = go.e.try_inverse().unwrap_or_else(Mat2::zeros) * a;
        let duf = gf.e.try_inverse().unwrap_or_else(Mat2::zeros) * bf;
        let to = (go.t * a)[0];
        let dpsi = to - w[2] + (gf.t * bf)[0];
        [duo.x, duo.y, duf.x, duf.y, dpsi, -to]
    }

    /// One RK4 step of length `h` in fixed charts.
    fn rk4(&self, s: &ContactState, phi: f64, v: &[f64; 2], w: &[f64; 3], h: f64) -> [f64; 6] {
        let po = self.object.patch(s.obj.region);
        let pf = self.tip.patch(s.tip.region);
        let x0 = [
            s.obj.uv.x, s.obj.uv.y, s.tip.uv.x, s.tip.uv.y, s.psi_rad, phi,
        ];
        let add = |x: &[f64; 6], k: &[f64; 6], f: f64| -> [f64; 6] {
            core::array::from_fn(|i| x[i] + f * k[i])
        };
        let k1 = self.deriv(&po, &pf, &x0, v, w);
        let k2 = self.deriv(&po, &pf, &add(&x0, &k1, h / 2.0), v, w);
        let k3 = self.deriv(&po, &pf, &add(&x0, &k2, h / 2.0), v, w);
        let k4 = self.deriv(&po, &pf, &add(&x0, &k3, h), v, w);
        core::array::from_fn(|i| x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// Re-charts after a step: projects onto the surface, picks the region's chart and
    /// carries psi and phi over through the 3D frame axes. `None` if a sharp edge was
    /// crossed.
    fn rechart(&self, s: &ContactState, x: &[f64; 6]) -> Option<(ContactState, f64)> {
        let po = self.object.patch(s.obj.region);
        let pf = self.tip.patch(s.tip.region);
        let go_old = po.geom(&Vec2::new(x[0], x[1]));
        if self.object.left_sharp_region(s.obj.region, &go_old.p) {
            return None;
        }
        let mut psi = x[4];
        let mut phi = x[5];
        // Object side.
        let (q, _) = self.object.project(&go_old.p);
        let region = self.object.region_of(&q, Some(s.obj.region));
        let obj = if region != s.obj.region {
            if !self.object.regions_join_smoothly() {
                return None;
            }
            let c = SurfaceCoord {
                region,
                uv: self.object.patch(region).coords(&q),
            };
            let gn = self.object.geom(&c);
            let (sp, cp) = psi.sin_cos();
            let xf = go_old.x * cp - go_old.y * sp;
            let xf = xf - gn.n * gn.n.dot(&xf);
            psi = (-(xf.dot(&gn.y))).atan2(xf.dot(&gn.x));
            let (sm, cm) = phi.sin_cos();
            let xm = go_old.x * cm + go_old.y * sm;
            let xm = xm - gn.n * gn.n.dot(&xm);
            phi = xm.dot(&gn.y).atan2(xm.dot(&gn.x));
            c
        } else {
            SurfaceCoord {
                region,
                uv: Vec2::new(x[0], x[1]),
            }
        };
        // Finger side.
        let gf_old = pf.geom(&Vec2::new(x[2], x[3]));
        let fregion = self.tip.region_of(&gf_old.p, Some(s.tip.region));
        let tip = if fregion != s.tip.region {
            let c = SurfaceCoord {
                region: fregion,
                uv: self.tip.patch(fregion).coords(&gf_old.p),
            };
            let gn = self.tip.geom(&c);
            let delta = gn.x.dot(&gf_old.y).atan2(gn.x.dot(&gf_old.x));
            psi += delta;
            c
        } else {
            SurfaceCoord {
                region: fregion,
                uv: Vec2::new(x[2], x[3]),
            }
        };
        Some((
            ContactState {
                obj,
                tip,
                psi_rad: wrap(psi),
            },
            wrap(phi),
        ))
    }

    /// Integrates the contact equations over `duration_s` with `steps` fixed RK4 steps
    /// for a constant relative motion. Stops at a sharp edge (bisecting the last step to
    /// 1e-6 of the step) and reports it.
    pub fn integrate(
        &self,
        start: &ContactState,
        motion: RelativeMotion,
        duration_s: f64,
        steps: usize,
    ) -> Integration {
        let tr = self.integrate_trace(start, motion, duration_s, steps, 1);
        Integration {
            state: *tr.states.last().unwrap_or(start),
            event: tr.event,
        }
    }

    /// As [`ContactKinematics::integrate`], recording the state at `samples` equally
    /// spaced times (`states[0]` = start, `states[samples]` = end; `steps` is rounded up
    /// to a multiple of `samples`). After a sharp-edge event the contact stays at the
    /// edge, so the remaining samples repeat the stopped state.
    pub fn integrate_trace(
        &self,
        start: &ContactState,
        motion: RelativeMotion,
        duration_s: f64,
        steps: usize,
        samples: usize,
    ) -> Trace {
        let (v, w) = motion.twist();
        let samples = samples.max(1);
        let per = steps.max(1).div_ceil(samples);
        let steps = per * samples;
        let h = duration_s / steps as f64;
        let mut s = *start;
        let mut phi = 0.0;
        let mut states = Vec::with_capacity(samples + 1);
        let mut motion_frames = Vec::with_capacity(samples + 1);
        let frame = |s: &ContactState, phi: f64| {
            let g = self.object.geom(&s.obj);
            let (sm, cm) = phi.sin_cos();
            (g.x * cm + g.y * sm, -g.x * sm + g.y * cm)
        };
        states.push(s);
        motion_frames.push(frame(&s, phi));
        let mut event = None;
        let still = matches!(motion, RelativeMotion::None) || duration_s == 0.0;
        'outer: for k in 0..steps {
            if !still {
                let x = self.rk4(&s, phi, &v, &w, h);
                match self.rechart(&s, &x) {
                    Some((n, p)) => {
                        s = n;
                        phi = p;
                    }
                    None => {
                        // Bisect the step for the edge.
                        let (mut lo, mut hi) = (0.0, h);
                        let mut best = (s, phi);
                        while hi - lo > 1e-6 * h {
                            let mid = 0.5 * (lo + hi);
                            let x = self.rk4(&s, phi, &v, &w, mid);
                            match self.rechart(&s, &x) {
                                Some(n) => {
                                    lo = mid;
                                    best = n;
                                }
                                None => hi = mid,
                            }
                        }
                        (s, phi) = best;
                        event = Some(ContactEvent::SharpEdge {
                            t_s: k as f64 * h + lo,
                        });
                        break 'outer;
                    }
                }
            }
            if (k + 1) % per == 0 {
                states.push(s);
                motion_frames.push(frame(&s, phi));
            }
        }
        while states.len() < samples + 1 {
            states.push(s);
            motion_frames.push(frame(&s, phi));
        }
        Trace {
            states,
            event,
            motion_frames,
        }
    }
}

/// Sampled result of an integration, see [`ContactKinematics::integrate_trace`].
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// States at the sample times (start included).
    pub states: Vec<ContactState>,
    /// Event that stopped the contact, if any.
    pub event: Option<ContactEvent>,
    /// Motion frame (x, y axes, object frame) at each sample time: the contact-frame
    /// axes of the interval start transported along the path, the axes the twist
    /// components refer to.
    pub motion_frames: Vec<(Vec3, Vec3)>,
}

impl Trace {
    /// The motion frame at the end of the interval.
    pub fn motion_frame_end(&self) -> (Vec3, Vec3) {
        self.motion_frames
            .last()
            .copied()
            .unwrap_or((Vec3::x(), Vec3::y()))
    }
}

fn wrap(a: f64) -> f64 {
    let t = core::f64::consts::TAU;
    let r = (a + core::f64::consts::PI).rem_euclid(t) - core::f64::consts::PI;
    if r.is_finite() { r } else { a }
}
