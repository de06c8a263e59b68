//! Who frees what. Every GPU object is freed explicitly, by `Destroy::destroy`, because only the
//! caller knows when the GPU has finished with it: Vulkan makes destroying an object that pending
//! commands still use undefined behaviour (spec, "Object Lifetime": all submitted commands that
//! refer to it must have completed execution), so `destroy` is an `unsafe fn` with that condition.
//!
//! Between creating its first object and returning, a constructor holds what it made in `Guard`s:
//! on an early return (`?`) the guards drop in reverse order of creation and free everything, and
//! the constructor `keep`s each one into the value it returns. Nothing a constructor made leaks on
//! an error path; `tests/tests/ownership.rs` fails each stage's construction at every object in
//! turn (`Context::fail_creation_after`) and checks the validation layer's leak report.

use crate::context::Context;
use ash::vk;
use std::ops::{Deref, DerefMut};

/// A GPU object, or a group of them, that its owner frees explicitly.
pub trait Destroy {
    /// Frees the object's Vulkan objects and memory.
    ///
    /// # Safety
    /// No command that uses `self` is pending: it was never submitted, or every submission that
    /// used it has completed (its fence signalled or the queue waited idle). Nothing that still
    /// holds one of its handles (a descriptor set, a framebuffer) is used afterwards.
    unsafe fn destroy(self, ctx: &Context);
}

/// Waits until the device is idle, then destroys `v`: the safe way to free what finished work
/// used (teardown, tests, a resize). Per-frame code that knows its fence has signalled calls the
/// unsafe `Destroy::destroy` instead, and says why it may.
pub fn destroy<T: Destroy>(ctx: &Context, v: T) {
    // SAFETY: after vkDeviceWaitIdle returns, every command submitted to the device has completed
    // (spec: it is equivalent to vkQueueWaitIdle on every queue). If it fails the device is lost,
    // and a lost device's pending commands count as complete for destruction (spec, "Lost
    // Device": objects may still be destroyed).
    unsafe {
        let _ = ctx.device.device_wait_idle();
        v.destroy(ctx)
    }
}

/// `v`, guarded (see `Guard`).
pub fn guard<T: Destroy>(ctx: &Context, v: T) -> Guard<'_, T> {
    Guard::new(ctx, v)
}

/// Holds an object that a constructor made until the constructor returns it (`keep`); dropped
/// before that — an error path — it destroys the object.
pub struct Guard<'c, T: Destroy> {
    ctx: &'c Context,
    value: Option<T>,
}

impl<'c, T: Destroy> Guard<'c, T> {
    pub fn new(ctx: &'c Context, value: T) -> Self {
        Guard {
            ctx,
            value: Some(value),
        }
    }

    /// The object, no longer guarded: its new owner frees it.
    pub fn keep(mut self) -> T {
        self.value
            .take()
            .expect("a guard holds its value until kept")
    }
}

impl<T: Destroy> Deref for Guard<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.value
            .as_ref()
            .expect("a guard holds its value until kept")
    }
}

impl<T: Destroy> DerefMut for Guard<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        self.value
            .as_mut()
            .expect("a guard holds its value until kept")
    }
}

impl<T: Destroy> Drop for Guard<'_, T> {
    fn drop(&mut self) {
        if let Some(v) = self.value.take() {
            // SAFETY: a guard lives only inside the constructor that made `v`; the constructor
            // either never submitted work that uses `v` or waited for it (`run_commands` waits),
            // and nothing outside it has seen `v`'s handles.
            unsafe { v.destroy(self.ctx) }
        }
    }
}

impl<T: Destroy> Destroy for Vec<T> {
    unsafe fn destroy(self, ctx: &Context) {
        for v in self.into_iter().rev() {
            v.destroy(ctx);
        }
    }
}

impl<T: Destroy, const N: usize> Destroy for [T; N] {
    unsafe fn destroy(self, ctx: &Context) {
        for v in self.into_iter().rev() {
            v.destroy(ctx);
        }
    }
}

impl<T: Destroy> Destroy for Option<T> {
    unsafe fn destroy(self, ctx: &Context) {
        if let Some(v) = self {
            v.destroy(ctx);
        }
    }
}

impl<T: Destroy, U: Destroy> Destroy for (T, U) {
    unsafe fn destroy(self, ctx: &Context) {
        self.1.destroy(ctx);
        self.0.destroy(ctx);
    }
}

/// Raw handles: the one destroy call of each type.
macro_rules! destroy_handle {
    ($($ty:ty => |$d:ident, $h:ident| $body:expr;)*) => {$(
        impl Destroy for $ty {
            unsafe fn destroy(self, ctx: &Context) {
                let ($d, $h) = (&ctx.device, self);
                $body
            }
        }
    )*};
}

destroy_handle! {
    vk::ImageView => |d, h| d.destroy_image_view(h, None);
    vk::Sampler => |d, h| d.destroy_sampler(h, None);
    vk::Pipeline => |d, h| d.destroy_pipeline(h, None);
    vk::PipelineLayout => |d, h| d.destroy_pipeline_layout(h, None);
    vk::DescriptorSetLayout => |d, h| d.destroy_descriptor_set_layout(h, None);
    vk::RenderPass => |d, h| d.destroy_render_pass(h, None);
    vk::Framebuffer => |d, h| d.destroy_framebuffer(h, None);
    vk::Fence => |d, h| d.destroy_fence(h, None);
    vk::Semaphore => |d, h| d.destroy_semaphore(h, None);
    vk::QueryPool => |d, h| d.destroy_query_pool(h, None);
    vk::ShaderModule => |d, h| d.destroy_shader_module(h, None);
    vk::Buffer => |d, h| d.destroy_buffer(h, None);
    vk::Image => |d, h| d.destroy_image(h, None);
    vk::DeviceMemory => |d, h| d.free_memory(h, None);
}

/// A set from the context's pool (created with FREE_DESCRIPTOR_SET, so sets are freed one by one).
impl Destroy for vk::DescriptorSet {
    unsafe fn destroy(self, ctx: &Context) {
        if self != vk::DescriptorSet::null() {
            let _ = ctx
                .device
                .free_descriptor_sets(ctx.descriptor_pool, &[self]);
            ctx.count_sets(-1);
        }
    }
}

impl Destroy for vk::CommandBuffer {
    unsafe fn destroy(self, ctx: &Context) {
        ctx.device.free_command_buffers(ctx.command_pool, &[self]);
    }
}
