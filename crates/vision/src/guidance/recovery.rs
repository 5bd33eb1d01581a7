//! The camera-move recovery (SPEC §4): the markers back-projected onto the tangent plane, the
//! recovery's estimate request, and the map re-measured with its estimate.

use super::*;

impl VisionGuidance {
    /// Starts the recovery from a camera move (SPEC §4) with the tool resting on the surface at
    /// `contact` (a point of the undeformed surface) with normal `normal`: the markers' 3-D
    /// positions are the old estimate's rays through their old images met with that tangent
    /// plane (exact on a plane, an approximation on a curved surface); from now on the tool
    /// marker's images are collected while the controller turns the tool about its tip.
    pub fn begin_recovery(
        &mut self,
        contact: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> Result<(), VisionError> {
        let Some(estimate) = self.estimate else {
            return Err(VisionError::NoEstimate);
        };
        let Some(map) = &self.map_of_estimate else {
            return Err(VisionError::NoMap);
        };
        let k = &self.params.intrinsics;
        let slots = self.marker_points.iter_mut().zip(map.positions());
        for (marker, (slot, pixel)) in slots.enumerate() {
            *slot = back_project(&estimate, k, pixel, contact, normal)
                .ok_or(VisionError::MarkerRayAlongSurface { marker })?;
        }
        self.recovering = true;
        self.set_collecting(true);
        Ok(())
    }

    /// Where the path's first two markers lie on the tangent plane through `contact` (a point
    /// of the undeformed surface) with normal `normal`: their rays through the estimate met
    /// with that plane (exact on a plane). `None` without an estimate or a path of two
    /// markers, or with a ray along the plane.
    pub fn path_start_on(
        &self,
        contact: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> Option<[Vector3<f64>; 2]> {
        let (estimate, path) = (self.estimate.as_ref()?, self.path.as_ref()?);
        let k = &self.params.intrinsics;
        let on = |pixel| back_project(estimate, k, pixel, contact, normal);
        match path.points() {
            [first, second, ..] => Some([on(first)?, on(second)?]),
            _ => None,
        }
    }

    /// The recovery's estimate request: matches the markers of the latest frame to the old
    /// map (the best similarity transform through a pair of consecutive markers); the camera is
    /// to be estimated from the matched markers (on the surface) and the tool-marker points
    /// (≈ 0.1 m above it — two layers, so the estimate is the non-coplanar DLT).
    pub(super) fn fill_recovery_request(&mut self) -> Result<(), VisionError> {
        self.collecting = false;
        self.recovering = false;
        let Some(tracker) = &self.tracker else {
            return Err(VisionError::NoMap);
        };
        let old = *tracker.map();
        let n = old.len();
        let mut fresh = [Vector2::zeros(); MarkerMap::CAPACITY];
        let mut m = 0;
        for blob in self
            .latest_blobs
            .iter()
            .filter(|b| b.class == BlobClass::PathMarker)
        {
            if m < fresh.len() {
                fresh[m] = blob.centroid;
                m += 1;
            }
        }
        let (matched, _) = match_markers(old.positions(), &fresh[..m], 3.0);
        self.recovery_matched = [None; MarkerMap::CAPACITY];
        for (slot, found) in self.recovery_matched.iter_mut().zip(matched.iter().take(n)) {
            *slot = *found;
        }
        let markers = self
            .recovery_matched
            .iter()
            .take(n)
            .zip(self.marker_points.iter())
            .filter_map(|(found, point)| {
                found.map(|pixel| Correspondence {
                    point: *point,
                    pixel,
                })
            });
        self.request.fill(
            self.epoch,
            CalibrationPass::Recovery,
            self.pass_frames,
            self.points.iter().copied().chain(markers),
        );
        self.points.clear();
        Ok(())
    }

    /// Installs the recovery's estimate and re-measures the map: matched markers from the
    /// image, hidden ones projected with the new estimate.
    pub(super) fn install_recovery(&mut self, estimate: Estimate) -> Result<(), VisionError> {
        let Some(tracker) = &self.tracker else {
            return Err(VisionError::NoMap);
        };
        let n = tracker.map().len();
        let mut positions = [Vector2::zeros(); MarkerMap::CAPACITY];
        let known = self.recovery_matched.iter().zip(&self.marker_points);
        for (slot, (found, point)) in positions.iter_mut().zip(known).take(n) {
            *slot = match found {
                Some(pixel) => *pixel,
                None => estimate
                    .pose
                    .project(&self.params.intrinsics, point)
                    .ok_or(VisionError::NoMap)?,
            };
        }
        let map = MarkerMap::from_positions(&positions[..n])?;
        let path = ImagePath::new(map.positions()).ok_or(VisionError::NoMap)?;
        // The progress is kept as the same place between the same two markers: a move other
        // than a turn about the optical axis changes the image path's lengths.
        if let Some(old_path) = &self.path {
            self.progress_px = path.same_place(old_path, self.progress_px);
        }
        self.path = Some(path);
        if let Some(tracker) = &mut self.tracker {
            tracker.set_map(map);
        }
        self.map_of_estimate = Some(map);
        self.map_stale = false;
        self.estimate = Some(estimate);
        self.moved = false;
        self.over_threshold = 0;
        self.recalibrations += 1;
        Ok(())
    }
}

/// The point of pixel `pixel`'s ray through `estimate` on the plane through `contact` with
/// normal `normal` (`None`: the ray runs along the plane).
fn back_project(
    estimate: &Estimate,
    k: &CameraIntrinsics,
    pixel: &Vector2<f64>,
    contact: &Vector3<f64>,
    normal: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let centre = estimate.pose.centre();
    let x = k.pixel_to_normalised(pixel);
    let ray = estimate.pose.rotation.transpose() * Vector3::new(x.x, x.y, 1.0);
    let along = ray.dot(normal);
    (along.abs() >= 1e-9).then(|| centre + ray * ((contact - centre).dot(normal) / along))
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{overhead, with_markers};
    use super::*;

    #[test]
    fn a_marker_ray_along_the_tangent_plane_cannot_be_back_projected() {
        // The first marker straight under the camera: its ray is vertical.
        let mut v = with_markers(Vector3::new(0.6, 0.0, 0.0));
        v.estimate = Some(overhead());
        v.map_of_estimate = v.reference;
        let vertical_plane = Vector3::x();
        assert_eq!(
            v.begin_recovery(&Vector3::new(0.6, 0.0, 0.0), &vertical_plane),
            Err(VisionError::MarkerRayAlongSurface { marker: 0 })
        );
        assert!(!v.recovering);
        // On the table the markers are back-projected where they are.
        let table = Vector3::z();
        assert_eq!(v.begin_recovery(&Vector3::zeros(), &table), Ok(()));
        assert!(v.marker_points[0].norm() > 0.5 && v.marker_points[0].z.abs() < 1e-12);
        assert!(v.recovering && v.collecting);
    }

    #[test]
    fn a_recovery_needs_an_estimate_and_its_map() {
        let mut v = with_markers(Vector3::new(0.6, 0.0, 0.0));
        let table = Vector3::z();
        assert_eq!(
            v.begin_recovery(&Vector3::zeros(), &table),
            Err(VisionError::NoEstimate)
        );
        v.estimate = Some(overhead());
        assert_eq!(
            v.begin_recovery(&Vector3::zeros(), &table),
            Err(VisionError::NoMap)
        );
    }
}
