//! `dmbd roofline`: the machine's measured arithmetic peak per CPU kernel build and its
//! memory bandwidth (`backend::roofline`), the denominators of the `roofline` line that
//! `world --verbose` prints and of `results/cpu_perf.md`.

use anyhow::{Result, bail};
use clap::Args;

use crate::backend::roofline::{Peak, arithmetic_peak, memory_bandwidth};
use crate::backend::supported_simd;

/// `dmbd roofline` options.
#[derive(Debug, Args)]
pub struct RooflineArgs {
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Seconds each build's arithmetic probe runs (the best of five passes counts).
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
    /// MiB per array of the bandwidth triad (three arrays; 0 skips it). Choose well above
    /// the last-level cache.
    #[arg(long, default_value_t = 256)]
    bandwidth_mb: usize,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// The CPU's model name from /proc/cpuinfo (Linux), else "unknown CPU".
fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name") || l.starts_with("Model"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// Run `dmbd roofline`.
pub fn cmd_roofline(a: RooflineArgs) -> Result<i32> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 60.0) {
        bail!("--seconds: must be in (0, 60], got {}", a.seconds);
    }
    if a.bandwidth_mb > 4096 {
        bail!(
            "--bandwidth-mb: at most 4096 (three arrays of it are allocated), got {}",
            a.bandwidth_mb
        );
    }
    let peaks: Vec<Peak> = supported_simd()
        .into_iter()
        .rev()
        .filter_map(|s| arithmetic_peak(s, a.threads, a.seconds))
        .collect();
    let bandwidth = if a.bandwidth_mb > 0 {
        memory_bandwidth(a.bandwidth_mb, a.threads, 5)
    } else {
        None
    };
    let cpu = cpu_name();
    if a.json {
        let v = serde_json::json!({
            "cpu": cpu,
            "peaks": peaks,
            "bandwidth_gb_s": bandwidth,
            "bandwidth_array_mib": a.bandwidth_mb,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(0);
    }
    let threads = peaks.first().map_or(0, |p| p.threads);
    println!("cpu        {cpu} · {threads} worker threads");
    println!("build      lanes  op       GFLOP/s (all threads)  per thread");
    for p in &peaks {
        println!(
            "{:<10} {:>5}  {:<8} {:>21.1}  {:>10.1}",
            p.simd.name(),
            p.lanes,
            p.op,
            p.gflops,
            p.per_thread()
        );
    }
    match bandwidth {
        Some(bw) => println!(
            "memory     {bw:.1} GB/s (triad a = b + s·c over 3 × {} MiB, best of 5)",
            a.bandwidth_mb
        ),
        None if a.bandwidth_mb > 0 => println!("memory     not measured (no thread pool)"),
        None => {}
    }
    Ok(0)
}
