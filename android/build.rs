//! Links the Android cdylib for 16 KiB pages (Android 15+ devices may use them; 4 KiB devices are
//! unaffected): the same as `-C link-arg=-Wl,-z,max-page-size=16384`, but here it cannot be lost
//! to a RUSTFLAGS set by cargo-ndk or the environment. Nothing for host builds.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("android") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-z,max-page-size=16384");
    }
}
