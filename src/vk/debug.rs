//! VK_EXT_debug_utils object names and command-buffer labels, so that a capture (RenderDoc,
//! Nsight) and every validation message read like the code. Both are no-ops when the loader
//! does not offer debug utils.

use super::Context;
use ash::vk;
use std::ffi::CString;

impl Context {
    /// Names a Vulkan object.
    pub(crate) fn name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(d) = &self.debug_device else { return };
        let Ok(name) = CString::new(name) else { return };
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        // Naming is advisory: a failure here must not fail rendering.
        let _ = unsafe { d.set_debug_utils_object_name(&info) };
    }

    /// Opens a label around the commands recorded until the returned guard is dropped.
    pub(crate) fn label<'a>(&'a self, cmd: vk::CommandBuffer, name: &str) -> Label<'a> {
        if let (Some(d), Ok(name)) = (&self.debug_device, CString::new(name)) {
            let info = vk::DebugUtilsLabelEXT::default()
                .label_name(&name)
                .color([0.3, 0.6, 0.9, 1.0]);
            unsafe { d.cmd_begin_debug_utils_label(cmd, &info) };
        }
        Label { ctx: self, cmd }
    }
}

/// Closes its label on drop.
pub struct Label<'a> {
    ctx: &'a Context,
    cmd: vk::CommandBuffer,
}

impl Drop for Label<'_> {
    fn drop(&mut self) {
        if let Some(d) = &self.ctx.debug_device {
            unsafe { d.cmd_end_debug_utils_label(self.cmd) };
        }
    }
}
