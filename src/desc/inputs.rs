//! A frame's inputs (the host's depth and normals, its camera) and the image the AO goes to.

use crate::error::{Error, Result};
use ash::vk;
use glam::DMat4;

/// How the normal image stores a normal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormalEncoding {
    /// xyz hold the unit normal in [-1, 1] (float or SNORM formats, e.g. RGBA16F).
    #[default]
    Xyz,
    /// xyz hold n * 0.5 + 0.5 (UNORM formats, e.g. RGBA8 or A2B10G10R10).
    XyzUnorm,
    /// xy hold the octahedral encoding of the normal in [-1, 1] (e.g. RG16_SNORM or RG16F).
    Octahedral,
}

/// Which space the normal image's normals are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormalSpace {
    /// World-space normals.
    #[default]
    World,
    /// The camera's view space (the `view` matrix of [`AoInputs`]).
    View,
}

/// A host's image to write the AO into instead of the module's own: the image, its view and
/// the view's subresource, described so that the module can check it (Vulkan cannot be asked
/// what a view was created with) and, at half resolution, move it between the upsample's
/// storage writes and the colour-attachment state the host hands it in and gets it back in.
#[derive(Debug, Clone, Copy)]
pub struct AoTarget {
    /// The image.
    pub image: vk::Image,
    /// A 2D colour view of the image (one layer, one mip level)...
    pub view: vk::ImageView,
    /// ...of this subresource of it.
    pub range: vk::ImageSubresourceRange,
    /// The image's format: the module's output format.
    pub format: vk::Format,
    /// The image's size: the module's image size.
    pub extent: vk::Extent2D,
    /// The image's usage: must contain COLOR_ATTACHMENT, and STORAGE for a module at half
    /// resolution or with the cosine estimator (its upsample is a compute pass).
    pub usage: vk::ImageUsageFlags,
}

impl AoTarget {
    /// The target for one of this crate's images (its whole view).
    pub(crate) fn of(image: &crate::vk::resources::Image) -> Self {
        Self {
            image: image.handle(),
            view: image.view(),
            range: image.range(),
            format: image.format(),
            extent: image.extent(),
            usage: image.usage(),
        }
    }

    /// Checks the target against the output the module writes: `format` and `extent`, with
    /// `usage` (COLOR_ATTACHMENT, and STORAGE when the module's upsample writes it).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] naming what differs.
    pub fn check(
        &self,
        format: vk::Format,
        extent: vk::Extent2D,
        usage: vk::ImageUsageFlags,
    ) -> Result<()> {
        if self.format != format {
            return Err(Error::InvalidArgument(format!(
                "AO target format {:?}, the module writes {format:?}",
                self.format
            )));
        }
        if self.extent != extent {
            return Err(Error::InvalidArgument(format!(
                "AO target size {}x{}, the module writes {}x{}",
                self.extent.width, self.extent.height, extent.width, extent.height
            )));
        }
        if !self.usage.contains(usage) {
            return Err(Error::InvalidArgument(format!(
                "AO target usage {:?} lacks {:?}",
                self.usage,
                usage & !self.usage
            )));
        }
        if self.range.level_count != 1 || self.range.layer_count != 1 {
            return Err(Error::InvalidArgument(format!(
                "AO target view covers {} mip levels and {} layers, not one of each",
                self.range.level_count, self.range.layer_count
            )));
        }
        Ok(())
    }
}

/// One frame's inputs, all the host's.
#[derive(Debug, Clone, Copy)]
pub struct AoInputs {
    /// A view of the depth aspect of the host's depth image (D16, D24S8, D32, D32S8: any
    /// format the device can sample), in `depth_layout`.
    pub depth: vk::ImageView,
    /// DEPTH_READ_ONLY_OPTIMAL, DEPTH_STENCIL_READ_ONLY_OPTIMAL, SHADER_READ_ONLY_OPTIMAL or
    /// GENERAL ([`DEPTH_INPUT_LAYOUTS`]).
    pub depth_layout: vk::ImageLayout,
    /// A view of the host's normal image (colour, any samplable format matching
    /// `normal_encoding`), in `normal_layout`.
    pub normal: vk::ImageView,
    /// SHADER_READ_ONLY_OPTIMAL or GENERAL ([`NORMAL_INPUT_LAYOUTS`]).
    pub normal_layout: vk::ImageLayout,
    /// How the normal image stores normals.
    pub normal_encoding: NormalEncoding,
    /// Which space the normals are in.
    pub normal_space: NormalSpace,
    /// World to view, in f64 (engines keep camera matrices relative to a nearby origin; give the
    /// true world transform here: the module composes it with the grid in f64).
    pub view: DMat4,
    /// View to clip: any invertible projection, reversed Z and infinite far planes included.
    pub projection: DMat4,
    /// True when the depth buffer is cleared to 0 and nearer is larger (reversed Z).
    pub reversed_z: bool,
}

/// The layouts [`AoInputs::depth_layout`] may name.
pub const DEPTH_INPUT_LAYOUTS: [vk::ImageLayout; 4] = [
    vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
    vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
    vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
    vk::ImageLayout::GENERAL,
];

/// The layouts [`AoInputs::normal_layout`] may name.
pub const NORMAL_INPUT_LAYOUTS: [vk::ImageLayout; 2] = [
    vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
    vk::ImageLayout::GENERAL,
];

impl AoInputs {
    /// NDC (x, y, depth) to world: the product of the two inverses, since inverting
    /// projection * view directly loses the digits of a small scene far from the world origin.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the view-projection matrix is not invertible.
    pub(crate) fn world_from_ndc(&self) -> Result<DMat4> {
        let world_from_ndc = self.view.inverse() * self.projection.inverse();
        if !world_from_ndc.is_finite() {
            return Err(Error::InvalidArgument(
                "the view-projection matrix is not invertible".into(),
            ));
        }
        Ok(world_from_ndc)
    }

    /// The depth of "no geometry": 0 with reversed Z, 1 without.
    pub(crate) fn far_depth(&self) -> f32 {
        if self.reversed_z {
            0.0
        } else {
            1.0
        }
    }

    /// The image layouts are ones a sampled image may be read in.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a layout not in [`DEPTH_INPUT_LAYOUTS`] or
    /// [`NORMAL_INPUT_LAYOUTS`].
    pub fn check_layouts(&self) -> Result<()> {
        if !DEPTH_INPUT_LAYOUTS.contains(&self.depth_layout) {
            return Err(Error::InvalidArgument(format!(
                "depth_layout {:?} is not one of {DEPTH_INPUT_LAYOUTS:?}",
                self.depth_layout
            )));
        }
        if !NORMAL_INPUT_LAYOUTS.contains(&self.normal_layout) {
            return Err(Error::InvalidArgument(format!(
                "normal_layout {:?} is not one of {NORMAL_INPUT_LAYOUTS:?}",
                self.normal_layout
            )));
        }
        Ok(())
    }
}

impl NormalEncoding {
    /// Every encoding: [`AoModule::new`](crate::AoModule::new) creates a pipeline for each.
    pub const ALL: [NormalEncoding; 3] = [
        NormalEncoding::Xyz,
        NormalEncoding::XyzUnorm,
        NormalEncoding::Octahedral,
    ];

    /// The shaders' specialization constant for the encoding.
    pub(crate) fn constant(self) -> u32 {
        match self {
            NormalEncoding::Xyz => 0,
            NormalEncoding::XyzUnorm => 1,
            NormalEncoding::Octahedral => 2,
        }
    }
}
