//! The pinhole camera of SPEC §1/§4: `p_c = R p_b + S` (4.30), `x_im = f x_c/z_c`,
//! `y_im = f y_c/z_c` (4.31), pixels `u = u₀ + x_im/s`, `v = v₀ + y_im/s`.

use nalgebra::{Matrix3, Vector2, Vector3};

/// Known intrinsics: focal length, pixel pitch, image size, principal point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraIntrinsics {
    /// Focal length `f`, m (0.0125).
    pub focal_m: f64,
    /// Pixel pitch `s`, m (16 µm).
    pub pixel_m: f64,
    pub width: usize,
    pub height: usize,
    /// Principal point, px ((127.5, 127.5): pixel centres at integers).
    pub u0: f64,
    pub v0: f64,
}

impl Default for CameraIntrinsics {
    /// SPEC §1: f = 12.5 mm, 256×256 pixels of 16 µm, principal point at the image centre.
    fn default() -> Self {
        Self {
            focal_m: 0.0125,
            pixel_m: 16e-6,
            width: 256,
            height: 256,
            u0: 127.5,
            v0: 127.5,
        }
    }
}

impl CameraIntrinsics {
    /// Metric image-plane coordinates of a pixel: `x_im = (u − u₀)·s` (SPEC §4).
    pub fn pixel_to_image_plane(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            (pixel.x - self.u0) * self.pixel_m,
            (pixel.y - self.v0) * self.pixel_m,
        )
    }

    /// Pixel of metric image-plane coordinates: `u = u₀ + x_im/s`.
    pub fn image_plane_to_pixel(&self, image: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.u0 + image.x / self.pixel_m,
            self.v0 + image.y / self.pixel_m,
        )
    }

    /// Normalised coordinates `x̃ = x_im/f` of a pixel.
    pub fn pixel_to_normalised(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        self.pixel_to_image_plane(pixel) / self.focal_m
    }

    /// Whether a pixel position lies inside the image (pixel centres 0..width−1).
    pub fn contains(&self, pixel: &Vector2<f64>) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < self.width as f64 - 0.5
            && pixel.y < self.height as f64 - 0.5
    }
}

/// The camera's pose: `p_c = R p_b + S` (paper (4.30)), `R` rotation base → camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl CameraPose {
    /// A base-frame point in camera coordinates, `R p + S`.
    pub fn to_camera(&self, p_base: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p_base + self.translation
    }

    /// The pixel of a base-frame point, or `None` behind the camera (`z_c ≤ 0`).
    pub fn project(
        &self,
        intrinsics: &CameraIntrinsics,
        p_base: &Vector3<f64>,
    ) -> Option<Vector2<f64>> {
        let pc = self.to_camera(p_base);
        if pc.z <= 1e-9 {
            return None;
        }
        let image = Vector2::new(pc.x, pc.y) * (intrinsics.focal_m / pc.z);
        Some(intrinsics.image_plane_to_pixel(&image))
    }

    /// The optical centre in the base frame, `C = −Rᵀ S`.
    pub fn centre(&self) -> Vector3<f64> {
        -(self.rotation.transpose() * self.translation)
    }

    /// The angle between two camera rotations, deg.
    pub fn rotation_error_deg(&self, other: &CameraPose) -> f64 {
        let r = self.rotation * other.rotation.transpose();
        let cos = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
        let v = Vector3::new(
            r[(2, 1)] - r[(1, 2)],
            r[(0, 2)] - r[(2, 0)],
            r[(1, 0)] - r[(0, 1)],
        );
        (0.5 * v.norm()).atan2(cos).to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_on_the_optical_axis_projects_to_the_principal_point() {
        let pose = CameraPose {
            rotation: Matrix3::identity(),
            translation: Vector3::new(0.0, 0.0, 2.0),
        };
        let k = CameraIntrinsics::default();
        let px = pose.project(&k, &Vector3::zeros()).unwrap();
        assert!((px - Vector2::new(127.5, 127.5)).norm() < 1e-12);
        // 2.56 mm on the image plane is 160 px; at 2 m that is 0.4096 m on the table.
        let px = pose.project(&k, &Vector3::new(0.4096, 0.0, 0.0)).unwrap();
        assert!((px.x - (127.5 + 160.0)).abs() < 1e-9);
        assert!(pose.project(&k, &Vector3::new(0.0, 0.0, -3.0)).is_none());
        assert!((pose.centre() - Vector3::new(0.0, 0.0, -2.0)).norm() < 1e-12);
    }
}
