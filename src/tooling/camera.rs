//! A right-handed look-at camera with a reversed-Z projection: perspective with an infinite far
//! plane, or orthographic with a far plane just behind the scene.
//!
//! Vulkan conventions: clip-space y points down the image (row 0 is the top), depth is in
//! [0, 1], and with reversed Z a depth of 1 is the near plane and 0 is the far plane (infinitely
//! far for perspective; the cleared value, meaning "no geometry").

use crate::bounds::Aabb;
use crate::error::{Error, Result};
use crate::tooling::scene::Scene;
use glam::{DMat4, DVec2, DVec3, DVec4};

/// A look-at camera, in f64 world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Camera position.
    pub eye: DVec3,
    /// Point the camera looks at (the image centre).
    pub target: DVec3,
    /// Approximate up direction; must not be parallel to `target - eye`.
    pub up: DVec3,
    /// Vertical field of view in degrees, strictly between 0 and 180 (ignored when
    /// `ortho_height` is set).
    pub fovy_degrees: f64,
    /// `Some(h)`: an orthographic projection whose view volume is `h` world units tall (width
    /// by the aspect); `None`: perspective.
    pub ortho_height: Option<f64>,
}

impl Camera {
    /// Checks that the camera defines a view and a projection.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for non-finite vectors, eye equal to target, an up vector that is
    /// zero or parallel to the view direction, a field of view outside (0, 180) degrees (for
    /// perspective) or an orthographic height that is not finite and positive.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(Error::InvalidArgument(m.into()));
        if !(self.eye.is_finite() && self.target.is_finite() && self.up.is_finite()) {
            return bad("camera eye, target and up must be finite");
        }
        let dir = self.target - self.eye;
        if dir.length() <= 0.0 {
            return bad("camera eye and target are the same point");
        }
        if dir.normalize().cross(self.up.normalize_or_zero()).length() < 1e-9 {
            return bad("camera up is zero or parallel to the view direction");
        }
        match self.ortho_height {
            Some(h) if !(h.is_finite() && h > 0.0) => {
                bad("ortho height must be finite and greater than 0")
            }
            Some(_) => Ok(()),
            None if !(self.fovy_degrees > 0.0 && self.fovy_degrees < 180.0) => {
                bad("fovy must be strictly between 0 and 180 degrees")
            }
            None => Ok(()),
        }
    }

    /// Right-handed look-at: the camera looks down its -z axis, +y up.
    pub fn view(&self) -> DMat4 {
        let f = (self.target - self.eye).normalize();
        let s = f.cross(self.up).normalize();
        let u = s.cross(f);
        DMat4::from_cols(
            DVec4::new(s.x, u.x, -f.x, 0.0),
            DVec4::new(s.y, u.y, -f.y, 0.0),
            DVec4::new(s.z, u.z, -f.z, 0.0),
            DVec4::new(-s.dot(self.eye), -u.dot(self.eye), f.dot(self.eye), 1.0),
        )
    }

    /// Perspective with an infinite far plane, not reversed: depth = 1 - near / view distance
    /// (the cleared value 1 is "no geometry"). Ignores `ortho_height`.
    pub fn projection_standard(&self, aspect: f64, near: f64) -> DMat4 {
        let f = 1.0 / (self.fovy_degrees.to_radians() * 0.5).tan();
        DMat4::from_cols(
            DVec4::new(f / aspect, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -f, 0.0, 0.0),
            DVec4::new(0.0, 0.0, -1.0, -1.0),
            DVec4::new(0.0, 0.0, -near, 0.0),
        )
    }

    /// The inverse of `view`, built from the camera's basis (no general matrix inverse: that
    /// loses the digits of a small scene far from the world origin).
    pub fn world_from_view(&self) -> DMat4 {
        let f = (self.target - self.eye).normalize();
        let s = f.cross(self.up).normalize();
        let u = s.cross(f);
        DMat4::from_cols(
            s.extend(0.0),
            u.extend(0.0),
            (-f).extend(0.0),
            self.eye.extend(1.0),
        )
    }

    /// Reversed-Z perspective with an infinite far plane: depth = near / view distance. Ignores
    /// `ortho_height` (see [`Self::projection_for`]).
    pub fn projection(&self, aspect: f64, near: f64) -> DMat4 {
        let f = 1.0 / (self.fovy_degrees.to_radians() * 0.5).tan();
        DMat4::from_cols(
            DVec4::new(f / aspect, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -f, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 0.0, -1.0),
            DVec4::new(0.0, 0.0, near, 0.0),
        )
    }

    /// Orthographic, `ortho_height` tall (1 when unset), between view distances `near` and
    /// `far`: reversed, depth = (far - distance) / (far - near); standard, depth = (distance -
    /// near) / (far - near). Either way the cleared value is the far plane.
    pub fn projection_orthographic(
        &self,
        aspect: f64,
        near: f64,
        far: f64,
        reversed_z: bool,
    ) -> DMat4 {
        let h = self.ortho_height.unwrap_or(1.0);
        let depth = 1.0 / (far - near);
        let (scale, offset) = if reversed_z {
            (depth, far * depth)
        } else {
            (-depth, -near * depth)
        };
        DMat4::from_cols(
            DVec4::new(2.0 / (h * aspect), 0.0, 0.0, 0.0),
            DVec4::new(0.0, -2.0 / h, 0.0, 0.0),
            DVec4::new(0.0, 0.0, scale, 0.0),
            DVec4::new(0.0, 0.0, offset, 1.0),
        )
    }

    /// The camera's projection for an image of the given aspect looking at a scene with box
    /// `bounds`: perspective ([`Self::projection`] or [`Self::projection_standard`]) or, with
    /// `ortho_height`, [`Self::projection_orthographic`] between [`Self::near_plane`] and
    /// [`Self::far_plane`].
    pub fn projection_for(&self, aspect: f64, bounds: &Aabb, reversed_z: bool) -> DMat4 {
        let near = self.near_plane(bounds);
        match (self.ortho_height, reversed_z) {
            (Some(_), _) => {
                self.projection_orthographic(aspect, near, self.far_plane(bounds), reversed_z)
            }
            (None, true) => self.projection(aspect, near),
            (None, false) => self.projection_standard(aspect, near),
        }
    }

    /// The far plane of the orthographic projection: beyond the farthest corner of `bounds`
    /// along the view direction, with a margin so that no surface lands on the cleared depth.
    pub fn far_plane(&self, bounds: &Aabb) -> f64 {
        let f = (self.target - self.eye).normalize();
        let mut farthest = f64::NEG_INFINITY;
        for k in 0..8 {
            let pick = |bit: usize, lo: f64, hi: f64| if k & bit == 0 { lo } else { hi };
            let corner = DVec3::new(
                pick(1, bounds.min.x, bounds.max.x),
                pick(2, bounds.min.y, bounds.max.y),
                pick(4, bounds.min.z, bounds.max.z),
            );
            farthest = farthest.max((corner - self.eye).dot(f));
        }
        let near = self.near_plane(bounds);
        let margin = 0.01 * bounds.diagonal().max(near);
        (farthest + margin).max(2.0 * near)
    }

    /// The world-space ray through a point of the image (`ndc` in [-1, 1]^2, y down), given
    /// [`Self::world_from_clip`]: from the eye for perspective, from the near plane along the
    /// view direction (parallel rays) for orthographic. Returns (origin, unit direction).
    pub fn ray(&self, world_from_clip: &DMat4, ndc: DVec2) -> (DVec3, DVec3) {
        let unproject = |depth: f64| {
            let p = *world_from_clip * DVec4::new(ndc.x, ndc.y, depth, 1.0);
            p.truncate() / p.w
        };
        match self.ortho_height {
            Some(_) => (unproject(1.0), (self.target - self.eye).normalize()),
            None => (self.eye, (unproject(0.5) - self.eye).normalize()),
        }
    }

    /// The camera a scene suggests (its defaults).
    pub fn of_scene(scene: &Scene) -> Self {
        scene.defaults.camera()
    }

    /// The near plane used for a scene with box `bounds`: reversed Z keeps precision at any near
    /// distance, so it only has to stay in front of the scene.
    pub fn near_plane(&self, bounds: &Aabb) -> f64 {
        let outside = (self.eye - self.eye.clamp(bounds.min, bounds.max)).length();
        (0.5 * outside).max(bounds.diagonal() * 1e-4)
    }

    /// Clip-from-world for an image of the given aspect (W / H) looking at a scene with box
    /// `bounds`, in f64.
    pub fn clip_from_world(&self, aspect: f64, bounds: &Aabb) -> DMat4 {
        self.projection_for(aspect, bounds, true) * self.view()
    }

    /// The inverse of [`Self::clip_from_world`], as the product of the two inverses (see
    /// [`Self::world_from_view`]: inverting the product loses a small far scene's digits).
    pub fn world_from_clip(&self, aspect: f64, bounds: &Aabb) -> DMat4 {
        self.world_from_view() * self.projection_for(aspect, bounds, true).inverse()
    }
}
