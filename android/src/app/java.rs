//! The few Android SDK calls NativeActivity has no NDK equivalent for, through JNI (the `jni`
//! crate android-activity itself uses): the CAMERA runtime permission, the display rotation, the
//! package name and an on-screen toast.

use android_activity::AndroidApp;
use anyhow::{anyhow, Result};
use jni::objects::{JObject, JString, JValue};
use jni::{jni_sig, jni_str, JavaVM};

use crate::orientation::Quarter;

const CAMERA: &str = "android.permission.CAMERA";
/// `PackageManager.PERMISSION_GRANTED`.
const PERMISSION_GRANTED: i32 = 0;
/// `Toast.LENGTH_LONG`.
const LENGTH_LONG: i32 = 1;

fn vm(app: &AndroidApp) -> JavaVM {
    // SAFETY: android-activity hands out the process's JavaVM pointer, valid for its lifetime.
    unsafe { JavaVM::from_raw(app.vm_as_ptr().cast()) }
}

/// Runs `f` with the JNI environment and the activity object on the calling thread.
fn with_activity<T>(
    app: &AndroidApp,
    f: impl FnOnce(&mut jni::Env, &JObject) -> jni::errors::Result<T>,
) -> Result<T> {
    let raw = app.activity_as_ptr() as jni::sys::jobject;
    vm(app)
        .attach_current_thread(|env| -> jni::errors::Result<T> {
            // SAFETY: the activity reference stays valid while `app` lives; `as_cast_raw` neither
            // owns nor deletes it.
            let activity = unsafe { env.as_cast_raw::<JObject>(&raw)? };
            f(env, &activity)
        })
        .map_err(|e| anyhow!("JNI: {e}"))
}

/// `Activity.checkSelfPermission(CAMERA) == PERMISSION_GRANTED`.
pub fn camera_permission_granted(app: &AndroidApp) -> Result<bool> {
    with_activity(app, |env, activity| {
        let name = JString::new(env, CAMERA)?;
        let r = env
            .call_method(
                activity,
                jni_str!("checkSelfPermission"),
                jni_sig!("(Ljava/lang/String;)I"),
                &[JValue::Object(&name)],
            )?
            .i()?;
        Ok(r == PERMISSION_GRANTED)
    })
}

/// `Activity.requestPermissions(new String[] { CAMERA }, 1)` on the Java main thread; the answer
/// shows up as `camera_permission_granted` once the dialog is gone (NativeActivity does not
/// forward `onRequestPermissionsResult`), which the app polls when it resumes.
pub fn request_camera_permission(app: &AndroidApp) {
    let a = app.clone();
    app.run_on_java_main_thread(Box::new(move || {
        let r = with_activity(&a, |env, activity| {
            let name = JString::new(env, CAMERA)?;
            let array = env.new_object_array(1, jni_str!("java/lang/String"), &name)?;
            env.call_method(
                activity,
                jni_str!("requestPermissions"),
                jni_sig!("([Ljava/lang/String;I)V"),
                &[JValue::Object(&array), JValue::Int(1)],
            )?;
            Ok(())
        });
        if let Err(e) = r {
            log::error!("requesting the CAMERA permission failed: {e:#}");
        }
    }));
}

/// `Activity.getWindowManager().getDefaultDisplay().getRotation()` as a quarter turn.
pub fn display_rotation(app: &AndroidApp) -> Result<Quarter> {
    let r = with_activity(app, |env, activity| {
        let wm = env
            .call_method(
                activity,
                jni_str!("getWindowManager"),
                jni_sig!("()Landroid/view/WindowManager;"),
                &[],
            )?
            .l()?;
        let display = env
            .call_method(
                &wm,
                jni_str!("getDefaultDisplay"),
                jni_sig!("()Landroid/view/Display;"),
                &[],
            )?
            .l()?;
        env.call_method(&display, jni_str!("getRotation"), jni_sig!("()I"), &[])?
            .i()
    })?;
    Quarter::from_surface_rotation(r).ok_or_else(|| anyhow!("Display.getRotation() returned {r}"))
}

/// `Context.getPackageName()`.
pub fn package_name(app: &AndroidApp) -> Result<String> {
    with_activity(app, |env, activity| {
        let s = env
            .call_method(
                activity,
                jni_str!("getPackageName"),
                jni_sig!("()Ljava/lang/String;"),
                &[],
            )?
            .l()?;
        let s = env.cast_local::<JString>(s)?;
        s.try_to_string(env)
    })
}

/// A long toast with `text`, shown from the Java main thread (the only one with a Java looper).
pub fn toast(app: &AndroidApp, text: &str) {
    let a = app.clone();
    let text = text.to_owned();
    app.run_on_java_main_thread(Box::new(move || {
        let r = with_activity(&a, |env, activity| {
            let s = JString::new(env, &text)?;
            let t = env
                .call_static_method(
                    jni_str!("android/widget/Toast"),
                    jni_str!("makeText"),
                    jni_sig!("(Landroid/content/Context;Ljava/lang/CharSequence;I)Landroid/widget/Toast;"),
                    &[JValue::Object(activity), JValue::Object(&s), JValue::Int(LENGTH_LONG)],
                )?
                .l()?;
            env.call_method(&t, jni_str!("show"), jni_sig!("()V"), &[])?;
            Ok(())
        });
        if let Err(e) = r {
            log::error!("showing a toast failed: {e:#}");
        }
    }));
}
