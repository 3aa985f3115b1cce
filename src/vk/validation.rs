//! The debug-utils messenger: counts what the validation layer says and keeps the text.
//!
//! Tests and `--validate` fail on any error or warning that is not on [`ALLOW_LIST`].

use ash::vk;
use std::ffi::{c_void, CStr};
use std::sync::Mutex;

/// Messages that are expected and carry no information about this crate's use of Vulkan.
/// Each entry: (a substring of the message id name, why it is allowed).
pub const ALLOW_LIST: &[(&str, &str)] = &[
    (
        "specialuse-extension-debugging",
        "best practices flags VK_EXT_debug_utils and VK_EXT_validation_features themselves as \
         debugging extensions; they are on because validation was asked for",
    ),
    (
        "BestPractices-vkCreateCommandPool-command-buffer-reset",
        "the CLI and tests re-record one command buffer per frame and reset it individually; \
         the advice (reset whole pools) is a driver-specific performance hint",
    ),
];

/// One message from the validation layer.
#[derive(Debug, Clone)]
pub struct ValidationMessage {
    /// WARNING or ERROR.
    pub severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    /// The message id name, e.g. `SYNC-HAZARD-WRITE-AFTER-READ`.
    pub id_name: String,
    /// The message text.
    pub text: String,
}

/// What the layer reported. Shared with the messenger callback through a raw pointer that the
/// context keeps alive for as long as the messenger exists.
#[derive(Debug, Default)]
pub struct ValidationLog {
    inner: Mutex<LogInner>,
}

#[derive(Debug, Default)]
struct LogInner {
    errors: u32,
    warnings: u32,
    allowed: u32,
    messages: Vec<ValidationMessage>,
}

/// Counts of what the layer reported: `errors` and `warnings` leave out the allow-listed
/// messages, which `allowed` counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ValidationCounts {
    /// Errors not on the allow-list.
    pub errors: u32,
    /// Warnings not on the allow-list.
    pub warnings: u32,
    /// Messages that matched [`ALLOW_LIST`] (not counted above).
    pub allowed: u32,
}

impl ValidationLog {
    /// The counts so far.
    pub fn counts(&self) -> ValidationCounts {
        let g = self.lock();
        ValidationCounts {
            errors: g.errors,
            warnings: g.warnings,
            allowed: g.allowed,
        }
    }

    /// Every error and warning not on the allow-list, in the order reported.
    pub fn messages(&self) -> Vec<ValidationMessage> {
        self.lock().messages.clone()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, LogInner> {
        // A poisoned lock only means a panic elsewhere while holding it; the counts stay usable.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn record(&self, severity: vk::DebugUtilsMessageSeverityFlagsEXT, id_name: &str, text: &str) {
        let mut g = self.lock();
        if ALLOW_LIST.iter().any(|(id, _)| id_name.contains(id)) {
            g.allowed += 1;
            return;
        }
        if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
            g.errors += 1;
        } else {
            g.warnings += 1;
        }
        g.messages.push(ValidationMessage {
            severity,
            id_name: id_name.to_owned(),
            text: text.to_owned(),
        });
    }
}

/// # Safety
/// `user_data` must point to a live `ValidationLog` (the context owns it and outlives the
/// messenger).
pub(crate) unsafe extern "system" fn messenger_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut c_void,
) -> vk::Bool32 {
    if data.is_null() || user_data.is_null() {
        return vk::FALSE;
    }
    let log = &*(user_data as *const ValidationLog);
    let data = &*data;
    let cstr = |p: *const std::ffi::c_char| {
        if p.is_null() {
            String::new()
        } else {
            CStr::from_ptr(p).to_string_lossy().into_owned()
        }
    };
    log.record(
        severity,
        &cstr(data.p_message_id_name),
        &cstr(data.p_message),
    );
    vk::FALSE
}

/// A messenger that records warnings and errors into `log`, for hosts that want the same
/// counting (chain it into instance creation too). `log` must outlive the messenger.
pub fn messenger_create_info(
    log: *const ValidationLog,
) -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(
            vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
        )
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(messenger_callback))
        .user_data(log as *mut c_void)
}
