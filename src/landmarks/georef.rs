//! From image points to the ground and back, for a nadir pinhole camera over flat ground
//! (DESIGN §4.6).
//!
//! A frame pose (x, y, yaw) and a camera of height h and intrinsics (f_x, f_y, c_x, c_y) take an
//! image point (u, v), in full-resolution pixels, to the ground point
//! (x, y) + R(yaw)·((u − c_x)·h/f_x, (v − c_y)·h/f_y), where R(yaw) is the counter-clockwise
//! rotation [[cos, −sin], [sin, cos]]. [`image_from_ground`] is its exact inverse.

use crate::dataset::Camera;
use crate::dataset::poses::FramePose;

/// The ground point, metres in the local frame, that image point `(u_px, v_px)` of a frame taken
/// at `pose` shows.
pub fn ground_from_image(pose: &FramePose, camera: &Camera, u_px: f64, v_px: f64) -> [f64; 2] {
    let a = (u_px - camera.cx_px) * camera.height_m / camera.fx_px;
    let b = (v_px - camera.cy_px) * camera.height_m / camera.fy_px;
    let (sin, cos) = pose.yaw_rad.sin_cos();
    [pose.x_m + cos * a - sin * b, pose.y_m + sin * a + cos * b]
}

/// The image point, full-resolution pixels, at which a frame taken at `pose` shows ground point
/// `ground_m`; the inverse of [`ground_from_image`].
pub fn image_from_ground(pose: &FramePose, camera: &Camera, ground_m: [f64; 2]) -> [f64; 2] {
    let dx = ground_m[0] - pose.x_m;
    let dy = ground_m[1] - pose.y_m;
    let (sin, cos) = pose.yaw_rad.sin_cos();
    let a = cos * dx + sin * dy;
    let b = -sin * dx + cos * dy;
    [
        a * camera.fx_px / camera.height_m + camera.cx_px,
        b * camera.fy_px / camera.height_m + camera.cy_px,
    ]
}

/// Whether a frame of `width`×`height` pixels taken at `pose` sees ground point `ground_m`
/// (borders included: 0 ≤ u ≤ width, 0 ≤ v ≤ height).
pub fn frame_sees(
    pose: &FramePose,
    camera: &Camera,
    width: u32,
    height: u32,
    ground_m: [f64; 2],
) -> bool {
    let [u, v] = image_from_ground(pose, camera, ground_m);
    (0.0..=f64::from(width)).contains(&u) && (0.0..=f64::from(height)).contains(&v)
}

/// Half the diagonal of a frame's footprint on the ground, metres, measured from the pose (the
/// principal point may lie anywhere in the frame, so from the farthest corner).
pub fn footprint_radius_m(camera: &Camera, width: u32, height: u32) -> f64 {
    let w = f64::from(width);
    let h = f64::from(height);
    let dx = camera.cx_px.abs().max((w - camera.cx_px).abs()) * camera.height_m / camera.fx_px;
    let dy = camera.cy_px.abs().max((h - camera.cy_px).abs()) * camera.height_m / camera.fy_px;
    dx.hypot(dy)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::dataset::Extra;
    use proptest::prelude::*;

    fn camera(h: f64, fx: f64, fy: f64, cx: f64, cy: f64) -> Camera {
        Camera {
            height_m: h,
            fx_px: fx,
            fy_px: fy,
            cx_px: cx,
            cy_px: cy,
            extra: Extra::new(),
        }
    }

    #[test]
    fn hand_computed_case() {
        // h/fx = 0.9/3000 = 0.0003 m/px, h/fy = 0.9/1500 = 0.0006 m/px.
        // (u, v) = (748, 383): offsets (100, −100) px → (0.03, −0.06) m in the camera frame.
        // yaw = 90°: R·(a, b) = (−b, a) = (0.06, 0.03); plus (1, 2) → (1.06, 2.03).
        let cam = camera(0.9, 3000.0, 1500.0, 648.0, 483.0);
        let pose = FramePose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let [x, y] = ground_from_image(&pose, &cam, 748.0, 383.0);
        assert!((x - 1.06).abs() < 1e-12, "{x}");
        assert!((y - 2.03).abs() < 1e-12, "{y}");
        // yaw = 30°: cos = √3/2, sin = 1/2; (a, b) = (0.03, −0.06):
        // x = 1 + 0.03·√3/2 + 0.06/2 = 1.055980762…, y = 2 + 0.03/2 − 0.06·√3/2 = 1.963038476…
        let pose = FramePose::new(1.0, 2.0, std::f64::consts::FRAC_PI_6);
        let [x, y] = ground_from_image(&pose, &cam, 748.0, 383.0);
        assert!((x - 1.055_980_762_113_533).abs() < 1e-12, "{x}");
        assert!((y - 1.963_038_475_772_933_7).abs() < 1e-12, "{y}");
        // The principal point is the pose's position.
        assert_eq!(ground_from_image(&pose, &cam, 648.0, 483.0), [1.0, 2.0]);
    }

    #[test]
    fn the_synthetic_camera_is_0_3_mm_per_pixel() {
        let cam = crate::synthetic::camera_for(&crate::synthetic::SynthConfig::default());
        let pose = FramePose::new(0.0, 0.0, 0.0);
        let [x, y] = ground_from_image(&pose, &cam, cam.cx_px + 10.0, cam.cy_px + 20.0);
        assert!((x - 0.003).abs() < 1e-12 && (y - 0.006).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn ground_to_image_and_back(
            x in -100.0..100.0f64, y in -100.0..100.0f64, yaw in -7.0..7.0f64,
            h in 0.2..3.0f64, fx in 500.0..6000.0f64, fy in 500.0..6000.0f64,
            cx in 0.0..2000.0f64, cy in 0.0..2000.0f64,
            dx in -1.0..1.0f64, dy in -1.0..1.0f64,
        ) {
            let cam = camera(h, fx, fy, cx, cy);
            let pose = FramePose::new(x, y, yaw);
            let ground = [x + dx, y + dy];
            let [u, v] = image_from_ground(&pose, &cam, ground);
            let back = ground_from_image(&pose, &cam, u, v);
            prop_assert!((back[0] - ground[0]).abs() < 1e-9, "{back:?} {ground:?}");
            prop_assert!((back[1] - ground[1]).abs() < 1e-9, "{back:?} {ground:?}");
        }
    }
}
