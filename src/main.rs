//! The `dmbd` binary: parse arguments, run, map the outcome to an exit code
//! (0 ok, 1 the plan failed validation, 2 bad input or usage).

/// The system allocator with byte counts, so that reports give the planner's own heap.
#[global_allocator]
static ALLOC: dmbd::memory::CountingAlloc = dmbd::memory::CountingAlloc;

fn main() {
    default_sigpipe();
    quiet_device_select_layer();
    std::process::exit(dmbd::cli::main());
}

/// Rust ignores SIGPIPE, so printing into a closed pipe (`dmbd worlds | head`) panics;
/// restore the Unix default, under which the process ends quietly like any other tool.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to its default at the start of `main`, before
    // any other thread exists; no handler runs Rust code.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Mesa's implicit Vulkan layer `VK_LAYER_MESA_device_select` connects to a Wayland
/// display to order the devices, and libwayland prints `error: XDG_RUNTIME_DIR is invalid
/// or not set in the environment.` to stderr on every instance when there is no session
/// (ssh, containers, CI) — twice per `auto` / `gpu` run, reading like a dmbd error. wgpu
/// picks its adapter itself, so without a session the layer has nothing to add: switch it
/// off through its documented `disable_environment` (`NODEVICE_SELECT=1`), unless the user
/// steers device selection (`NODEVICE_SELECT`, `MESA_VK_DEVICE_SELECT`, `DRI_PRIME`).
fn quiet_device_select_layer() {
    let has_session =
        std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
    let steered = ["NODEVICE_SELECT", "MESA_VK_DEVICE_SELECT", "DRI_PRIME"]
        .iter()
        .any(|v| std::env::var_os(v).is_some());
    if !has_session && !steered {
        // SAFETY: first statement of `main`: no other thread exists yet that could read
        // or write the environment concurrently.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}
