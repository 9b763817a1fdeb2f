use std::ffi::{c_void, CStr};
use std::sync::{Arc, Mutex};

use ash::{ext::debug_utils, vk};

use super::error::{GpuError, VkContext};
use super::Result;

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Whether to load the Khronos validation layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Validation {
    /// No layer.
    Off,
    /// Load it and record every message; a missing layer is an error.
    Required,
    /// As Required, plus the layer's synchronization validation (hazards between commands and
    /// submissions that no barrier or semaphore orders).
    Synchronization,
}

/// The Vulkan loader, instance and (with validation) a debug messenger that records messages.
pub struct Instance {
    // Keeps the loader library loaded while the instance lives.
    _entry: ash::Entry,
    pub(crate) raw: ash::Instance,
    debug: Option<(debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    // The messenger's user data points into this Arc, which outlives the messenger.
    messages: Arc<Mutex<Vec<String>>>,
}

unsafe extern "system" fn record_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes a valid callback-data pointer for the duration of the call, and
    // `user` points to the instance's message store, which outlives the messenger.
    let (text, store) = unsafe {
        let msg = (*data)
            .message_as_c_str()
            .map(|m| m.to_string_lossy().into_owned());
        (
            msg.unwrap_or_default(),
            &*(user as *const Mutex<Vec<String>>),
        )
    };
    if let Ok(mut v) = store.lock() {
        v.push(format!("[{severity:?}] {text}"));
    }
    vk::FALSE
}

impl Instance {
    /// Loads Vulkan and creates an instance (API 1.3 requested; devices must offer 1.2).
    pub fn new(validation: Validation) -> Result<Arc<Self>> {
        // SAFETY: loading the system loader library; no Vulkan state exists yet.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| GpuError::Loader(e.to_string()))?;
        let mut layers = Vec::new();
        let mut extensions = Vec::new();
        if validation != Validation::Off {
            // SAFETY: plain enumeration on a loaded entry.
            let available = unsafe { entry.enumerate_instance_layer_properties() }
                .vk("vkEnumerateInstanceLayerProperties")?;
            let present = available
                .iter()
                .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
            if !present {
                return Err(GpuError::NoValidationLayer);
            }
            layers.push(VALIDATION_LAYER.as_ptr());
            extensions.push(debug_utils::NAME.as_ptr());
            if validation == Validation::Synchronization {
                extensions.push(ash::ext::validation_features::NAME.as_ptr());
            }
        }
        let sync = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&sync);
        let app = vk::ApplicationInfo::default()
            .application_name(c"lfsn")
            .engine_name(c"lfsn")
            .api_version(vk::API_VERSION_1_3);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if validation == Validation::Synchronization {
            info = info.push_next(&mut features);
        }
        // SAFETY: `info` and the name arrays it points to outlive the call.
        let raw = unsafe { entry.create_instance(&info, None) }.vk("vkCreateInstance")?;

        let messages = Arc::new(Mutex::new(Vec::new()));
        let debug = if validation != Validation::Off {
            let loader = debug_utils::Instance::new(&entry, &raw);
            let severity = vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR;
            let types = vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE;
            let ci = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(severity)
                .message_type(types)
                .pfn_user_callback(Some(record_message))
                .user_data(Arc::as_ptr(&messages) as *mut c_void);
            // SAFETY: valid instance with debug_utils enabled; the user data outlives the messenger.
            let messenger = unsafe { loader.create_debug_utils_messenger(&ci, None) };
            match messenger {
                Ok(m) => Some((loader, m)),
                Err(e) => {
                    // SAFETY: nothing else was created from this instance yet.
                    unsafe { raw.destroy_instance(None) };
                    return Err(GpuError::Vk {
                        call: "vkCreateDebugUtilsMessengerEXT",
                        result: e,
                    });
                }
            }
        } else {
            None
        };
        Ok(Arc::new(Instance {
            _entry: entry,
            raw,
            debug,
            messages,
        }))
    }

    /// The shared store of validation messages; it outlives the instance, so messages reported
    /// while the device and instance are destroyed can still be read.
    pub fn validation_messages(&self) -> Arc<Mutex<Vec<String>>> {
        self.messages.clone()
    }

    /// Whether the validation layer is loaded.
    pub fn validating(&self) -> bool {
        self.debug.is_some()
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: every device made from this instance holds an Arc to it, so none is alive now.
        unsafe {
            if let Some((loader, messenger)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            self.raw.destroy_instance(None);
        }
    }
}
