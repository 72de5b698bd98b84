//! The plugin finds MuJoCo's library through its own RUNPATH (the folder
//! mujoco-rs linked against, MUJOCO_DYNAMIC_LINK_DIR), so the console loads it
//! with no LD_LIBRARY_PATH.
fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(lib) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
