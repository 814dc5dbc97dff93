//! Camera model and HSR head kinematics shared by the data set renderer and the node.
//!
//! Frames: the world is X forward (from the robot), Y left, Z up, with the floor at
//! Z = 0 and the robot's base at the origin. The camera optical frame is the ROS one:
//! x right, y down, z forward; depth images store z (not the ray length).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;

pub type Vec3 = Vector3<f64>;

/// Pinhole intrinsics of a depth camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// The Asus Xtion Pro Live depth camera on the HSR head, at VGA resolution
    /// (../shared/FIELD-NOTES.md: f = 570.34 px, cx/cy = 314.5/235.5).
    pub const XTION: Intrinsics = Intrinsics {
        width: 640,
        height: 480,
        fx: 570.3,
        fy: 570.3,
        cx: 314.5,
        cy: 235.5,
    };

    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// HSR-B joint ranges (../shared/FIELD-NOTES.md).
pub mod hsr {
    pub const ARM_LIFT_MIN: f64 = 0.0;
    pub const ARM_LIFT_MAX: f64 = 0.69;
    pub const HEAD_TILT_MIN: f64 = -1.57;
    pub const HEAD_TILT_MAX: f64 = 0.52;
    pub const HEAD_PAN_MIN: f64 = -3.84;
    pub const HEAD_PAN_MAX: f64 = 1.75;
    /// The joints' ranges as (min, max) pairs, for [`joint_reading_ok`].
    pub const HEAD_PAN_RAD: (f64, f64) = (HEAD_PAN_MIN, HEAD_PAN_MAX);
    pub const HEAD_TILT_RAD: (f64, f64) = (HEAD_TILT_MIN, HEAD_TILT_MAX);
    pub const ARM_LIFT_M: (f64, f64) = (ARM_LIFT_MIN, ARM_LIFT_MAX);
    /// Encoders read a little past the limits (calibration, overshoot); a reading
    /// further out than this is not a joint position (rad or m).
    pub const JOINT_TOLERANCE: f64 = 0.05;

    /// Whether `v` is a reading the joint of `range` can give.
    pub fn joint_reading_ok(v: f64, range: (f64, f64)) -> bool {
        v >= range.0 - JOINT_TOLERANCE && v <= range.1 + JOINT_TOLERANCE
    }

    /// Height of the head RGB-D sensor above the floor (m) from the arm lift joint
    /// (the torso mimics it at half the rate) and the head tilt: the approximation of
    /// the head v3 URDF in ../shared/FIELD-NOTES.md,
    /// `0.752 + 0.5 lift + 0.248 cos(tilt) - 0.079 sin(tilt)`. As a rotation about the
    /// tilt axis (0.752 m + 0.5 lift above the floor) it places the optical centre
    /// 0.248 m above and 0.079 m behind the axis at tilt 0. A TF lookup on the robot is
    /// authoritative.
    ///
    /// ```
    /// use mmcgan::geometry::hsr::camera_height;
    /// // Arm down, head level: the camera is 1.0 m above the floor.
    /// assert!((camera_height(0.0, 0.0) - 1.0).abs() < 1e-9);
    /// // Lifting the arm by 0.4 m raises the torso, and so the head, by 0.2 m.
    /// assert!((camera_height(0.4, 0.0) - 1.2).abs() < 1e-9);
    /// ```
    pub fn camera_height(arm_lift: f64, head_tilt: f64) -> f64 {
        0.752 + 0.5 * arm_lift + 0.248 * head_tilt.cos() - 0.079 * head_tilt.sin()
    }

    /// Horizontal offset (m) of the optical centre ahead of the tilt axis, from the same
    /// rotation as [`camera_height`]: looking down swings the camera forward.
    pub fn camera_forward_offset(head_tilt: f64) -> f64 {
        -0.079 * head_tilt.cos() - 0.248 * head_tilt.sin()
    }
}

/// Where the camera is and where it looks, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    pub position: Vec3,
    /// Optical axis (unit).
    pub forward: Vec3,
    /// Image x axis (unit).
    pub right: Vec3,
    /// Image y axis (unit).
    pub down: Vec3,
}

impl CameraPose {
    /// A camera at `position`, turned by `pan` about Z (positive = left) and tilted by
    /// `tilt` (negative = looking down), as the HSR head joints do.
    pub fn from_pan_tilt(position: Vec3, pan: f64, tilt: f64) -> Self {
        let (sp, cp) = pan.sin_cos();
        let (st, ct) = tilt.sin_cos();
        let forward = Vec3::new(ct * cp, ct * sp, st);
        let right = Vec3::new(sp, -cp, 0.0);
        let down = forward.cross(&right);
        Self {
            position,
            forward,
            right,
            down,
        }
    }

    /// Direction through pixel (u, v), scaled so that its component along the optical
    /// axis is 1: a point `position + z * dir` has depth z.
    pub fn pixel_ray(&self, k: &Intrinsics, u: f64, v: f64) -> Vec3 {
        self.forward + self.right * ((u - k.cx) / k.fx) + self.down * ((v - k.cy) / k.fy)
    }

    /// Projects a world point to (u, v, depth); None behind the camera.
    pub fn project(&self, k: &Intrinsics, p: &Vec3) -> Option<(f64, f64, f64)> {
        let d = p - self.position;
        let z = d.dot(&self.forward);
        if z <= 1e-9 {
            return None;
        }
        let u = k.cx + k.fx * d.dot(&self.right) / z;
        let v = k.cy + k.fy * d.dot(&self.down) / z;
        Some((u, v, z))
    }
}

/// The metadata v_meta of one observation (the paper's x_v inputs beside the depth
/// image): where the camera is and how high the target area lies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// Height of the camera's optical centre above the floor, m.
    pub camera_height_m: f64,
    /// Height of the target area's surface above the floor, m.
    pub target_height_m: f64,
    /// Head tilt, rad (negative looks down).
    pub camera_angle_rad: f64,
}

impl Meta {
    /// Rejects values no HSR observation can have, naming the field.
    pub fn check(&self) -> Result<(), ModelError> {
        let fields = [
            ("camera height", self.camera_height_m, 0.0, 3.0, "m"),
            ("target height", self.target_height_m, -0.5, 3.0, "m"),
            (
                "camera angle",
                self.camera_angle_rad,
                -std::f64::consts::PI,
                std::f64::consts::PI,
                "rad",
            ),
        ];
        for (name, v, lo, hi, unit) in fields {
            if !v.is_finite() || v < lo || v > hi {
                return Err(ModelError::BadInput(format!(
                    "{name} {v} {unit} is outside [{lo}, {hi}] {unit}"
                )));
            }
        }
        Ok(())
    }

    pub fn to_array(self) -> [f32; 3] {
        [
            self.camera_height_m as f32,
            self.target_height_m as f32,
            self.camera_angle_rad as f32,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_height_matches_field_notes_range() {
        // Field notes: about 1.0-1.35 m at tilt 0 over the arm lift range.
        let low = hsr::camera_height(0.0, 0.0);
        let high = hsr::camera_height(hsr::ARM_LIFT_MAX, 0.0);
        assert!((low - 1.0).abs() < 0.01, "{low}");
        assert!((high - 1.345).abs() < 0.01, "{high}");
    }

    #[test]
    fn camera_offsets_are_one_rigid_rotation() {
        // The optical centre stays at a fixed distance from the tilt axis.
        let r = (0.248f64.powi(2) + 0.079f64.powi(2)).sqrt();
        for t in [-1.5, -0.8, -0.3, 0.0, 0.4] {
            let up = hsr::camera_height(0.0, t) - 0.752;
            let fwd = hsr::camera_forward_offset(t);
            assert!(((up * up + fwd * fwd).sqrt() - r).abs() < 1e-12);
        }
        assert!(
            hsr::camera_forward_offset(-0.8) > 0.1,
            "looking down moves it forward"
        );
    }

    #[test]
    fn pixel_ray_round_trips_through_projection() {
        let k = Intrinsics::XTION;
        let pose = CameraPose::from_pan_tilt(Vec3::new(0.1, 0.0, 1.1), 0.2, -0.6);
        for &(u, v, z) in &[(10.0, 20.0, 0.7), (314.5, 235.5, 1.5), (600.0, 470.0, 3.0)] {
            let p = pose.position + pose.pixel_ray(&k, u, v) * z;
            let (u2, v2, z2) = pose.project(&k, &p).expect("in front");
            assert!((u - u2).abs() < 1e-9 && (v - v2).abs() < 1e-9 && (z - z2).abs() < 1e-9);
        }
    }

    #[test]
    fn looking_down_puts_the_floor_low_in_the_image() {
        let pose = CameraPose::from_pan_tilt(Vec3::new(0.0, 0.0, 1.0), 0.0, -0.5);
        let k = Intrinsics::XTION;
        let (_, v, _) = pose
            .project(&k, &Vec3::new(1.0, 0.0, 0.0))
            .expect("visible");
        assert!(v > k.cy);
        let (u, _, _) = pose
            .project(&k, &Vec3::new(1.5, -0.3, 0.5))
            .expect("visible");
        assert!(
            u > k.cx,
            "a point to the robot's right appears right of centre"
        );
    }
}
