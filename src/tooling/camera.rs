//! A right-handed look-at camera with a reversed-Z, infinite-far perspective projection.
//!
//! Vulkan conventions: clip-space y points down the image (row 0 is the top), depth is in
//! [0, 1], and with reversed Z a depth of 1 is the near plane and 0 is infinitely far (the
//! cleared value, meaning "no geometry").

use crate::bounds::Aabb;
use crate::error::{Error, Result};
use crate::tooling::scene::Scene;
use glam::{DMat4, DVec3, DVec4};

/// A look-at camera, in f64 world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Camera position.
    pub eye: DVec3,
    /// Point the camera looks at (the image centre).
    pub target: DVec3,
    /// Approximate up direction; must not be parallel to `target - eye`.
    pub up: DVec3,
    /// Vertical field of view in degrees, strictly between 0 and 180.
    pub fovy_degrees: f64,
}

impl Camera {
    /// Checks that the camera defines a view and a projection.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for non-finite vectors, eye equal to target, an up vector that is
    /// zero or parallel to the view direction, or a field of view outside (0, 180) degrees.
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
        if !(self.fovy_degrees > 0.0 && self.fovy_degrees < 180.0) {
            return bad("fovy must be strictly between 0 and 180 degrees");
        }
        Ok(())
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
    /// (the cleared value 1 is "no geometry").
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

    /// Reversed-Z perspective with an infinite far plane: depth = near / view distance.
    pub fn projection(&self, aspect: f64, near: f64) -> DMat4 {
        let f = 1.0 / (self.fovy_degrees.to_radians() * 0.5).tan();
        DMat4::from_cols(
            DVec4::new(f / aspect, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -f, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 0.0, -1.0),
            DVec4::new(0.0, 0.0, near, 0.0),
        )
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
        self.projection(aspect, self.near_plane(bounds)) * self.view()
    }

    /// The inverse of [`Self::clip_from_world`], as the product of the two inverses (see
    /// [`Self::world_from_view`]: inverting the product loses a small far scene's digits).
    pub fn world_from_clip(&self, aspect: f64, bounds: &Aabb) -> DMat4 {
        self.world_from_view() * self.projection(aspect, self.near_plane(bounds)).inverse()
    }
}
