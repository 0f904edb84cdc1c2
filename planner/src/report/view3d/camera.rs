//! A pinhole camera looking at the scene: world points to SVG pixels and depth.

use crate::geometry::Vec3;

/// Where a camera looks from: azimuth about world z (0: from +x, 90 deg: from +y) and
/// elevation above the world x-y plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Direction {
    /// Azimuth, rad.
    pub azimuth_rad: f64,
    /// Elevation, rad.
    pub elevation_rad: f64,
}

impl Direction {
    /// The unit vector from the target towards the eye (world).
    pub fn towards_eye(&self) -> Vec3 {
        let (a, e) = (self.azimuth_rad, self.elevation_rad);
        Vec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
    }
}

/// A perspective camera with world z up on the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    eye_m: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    /// Focal length, px.
    focal_px: f64,
    /// Image point of the optical axis, px.
    centre_px: (f64, f64),
    /// Image size, px.
    pub size_px: (f64, f64),
}

/// A projected point: image position (px, y down) and depth along the view axis (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projected {
    /// Image x, px.
    pub x: f64,
    /// Image y, px (down).
    pub y: f64,
    /// Distance in front of the eye along the view axis, m.
    pub depth_m: f64,
}

/// Nearest depth drawn, m: points closer than this are behind the camera for drawing.
const NEAR_M: f64 = 1e-3;

impl Camera {
    /// The camera looking from `dir` at `points` (world), framed so that all of them
    /// fill `margin` (0..1) of an image of `size_px`, with a vertical field of view of
    /// 30 degrees.
    pub fn framing(dir: Direction, points: &[Vec3], size_px: (f64, f64), margin: f64) -> Self {
        let (lo, hi) = points.iter().fold(
            (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let (target, radius) = if points.is_empty() {
            (Vec3::zeros(), 1.0)
        } else {
            let c = (lo + hi) / 2.0;
            let r = points.iter().map(|p| (p - c).norm()).fold(1e-3, f64::max);
            (c, r)
        };
        let fov_rad = 30f64.to_radians();
        let distance_m = radius / (fov_rad / 2.0).sin() * 1.05;
        let back = dir.towards_eye();
        let eye_m = target + back * distance_m;
        let forward = -back;
        // World z up on the image; looking straight down, world y is up.
        let up_hint = if back.z.abs() > 0.999 {
            Vec3::y()
        } else {
            Vec3::z()
        };
        let right = forward.cross(&up_hint).normalize();
        let up = right.cross(&forward);
        let mut cam = Camera {
            eye_m,
            forward,
            right,
            up,
            focal_px: size_px.1 / 2.0 / (fov_rad / 2.0).tan(),
            centre_px: (size_px.0 / 2.0, size_px.1 / 2.0),
            size_px,
        };
        // Tighten: scale and shift so the projected points' box fills the image.
        let proj: Vec<Projected> = points.iter().filter_map(|p| cam.project(p)).collect();
        if proj.len() >= 2 {
            let (x0, x1) = proj
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
                    (a.0.min(p.x), a.1.max(p.x))
                });
            let (y0, y1) = proj
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
                    (a.0.min(p.y), a.1.max(p.y))
                });
            let s = (margin * size_px.0 / (x1 - x0).max(1e-9))
                .min(margin * size_px.1 / (y1 - y0).max(1e-9));
            let (mx, my) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            cam.focal_px *= s;
            cam.centre_px = (
                size_px.0 / 2.0 - s * (mx - cam.centre_px.0),
                size_px.1 / 2.0 - s * (my - cam.centre_px.1),
            );
        }
        cam
    }

    /// `p` (world) on the image; `None` behind the camera.
    pub fn project(&self, p: &Vec3) -> Option<Projected> {
        let d = p - self.eye_m;
        let z = d.dot(&self.forward);
        (z > NEAR_M).then(|| Projected {
            x: self.centre_px.0 + self.focal_px * d.dot(&self.right) / z,
            y: self.centre_px.1 - self.focal_px * d.dot(&self.up) / z,
            depth_m: z,
        })
    }

    /// The image length, px, of `length_m` at `depth_m`.
    pub fn scale_px(&self, length_m: f64, depth_m: f64) -> f64 {
        self.focal_px * length_m / depth_m.max(NEAR_M)
    }

    /// The eye, world.
    pub fn eye_m(&self) -> Vec3 {
        self.eye_m
    }

    /// The unit view direction, world.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// The direction the light comes from (world, unit): over the viewer's left
    /// shoulder.
    pub fn light(&self) -> Vec3 {
        (-self.forward + self.up * 0.9 - self.right * 0.5).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Framing puts every point inside the image, the target's box fills `margin` of
    /// it on its tighter axis, and a point's image follows the pinhole law: twice as
    /// far along the view axis, half as far from the image centre.
    #[test]
    fn framed_points_fill_the_image_and_projection_is_central() {
        let pts = [
            Vec3::new(-0.5, -0.2, 0.0),
            Vec3::new(0.5, 0.2, 0.3),
            Vec3::new(0.0, 0.0, 1.0),
        ];
        let dir = Direction {
            azimuth_rad: 0.7,
            elevation_rad: 0.4,
        };
        let cam = Camera::framing(dir, &pts, (400.0, 300.0), 0.8);
        let proj: Vec<Projected> = pts.iter().map(|p| cam.project(p).unwrap()).collect();
        for p in &proj {
            assert!(
                (0.0..=400.0).contains(&p.x) && (0.0..=300.0).contains(&p.y),
                "{p:?}"
            );
        }
        let w = proj.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max)
            - proj.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        let h = proj.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max)
            - proj.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        assert!(((w / 400.0).max(h / 300.0) - 0.8).abs() < 1e-9, "{w} x {h}");
        // A point on the optical axis and one off it at two depths.
        let axis = cam.eye_m() + cam.forward() * 2.0;
        let c = cam.project(&axis).unwrap();
        let off = |z: f64| cam.project(&(cam.eye_m() + cam.forward() * z + cam.right * 0.1));
        let (near, far) = (off(1.0).unwrap(), off(2.0).unwrap());
        assert!(((near.x - c.x) - 2.0 * (far.x - c.x)).abs() < 1e-9);
        assert!((near.y - c.y).abs() < 1e-9 && (far.y - c.y).abs() < 1e-9);
        assert!(cam.project(&(cam.eye_m() - cam.forward())).is_none());
    }
}
