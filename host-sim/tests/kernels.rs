//! The kernels the host dispatches to (`host_sim::kernel`) give the portable kernel's bits on
//! this machine, the learner learns the same weights with each, and `TUTELAGE_KERNEL` is
//! honoured or refused with a one-line error. Kernels this CPU lacks are reported and skipped
//! (the core's `tests/kernels.rs` checks every lane width without target features anywhere).

#[path = "../../core/tests/kernel_cases/mod.rs"]
#[allow(dead_code)]
mod kernel_cases;

use host_sim::kernel::{Choice, HostKernel, KernelError};
use rand_core::SeedableRng;
use rand_xorshift::XorShiftRng;
use std::process::Command;
use tutelage_core::kernel::{Kernel, Portable};
use tutelage_core::{Action, Config, Grid, Hyper, Learner};

/// The kernels to check here, with a note on stderr for each one this CPU cannot run.
fn available() -> Vec<HostKernel> {
    Choice::ALL
        .into_iter()
        .filter_map(|c| match HostKernel::new(c) {
            Ok(k) => Some(k),
            Err(e) => {
                eprintln!("skipped: {e}");
                None
            }
        })
        .collect()
}

#[test]
fn every_kernel_gives_the_portable_bits() {
    let kernels = available();
    assert!(kernels.iter().any(|k| k.choice() == Choice::Portable));
    for k in kernels {
        let cases = kernel_cases::check_against_portable(k);
        eprintln!("{}: {cases} cases equal", k.choice());
    }
}

/// The batch width of every dispatched kernel gives each lane the portable kernel's bits (the
/// core's `tests/batch.rs` checks the widths without target features).
#[test]
fn every_kernel_batches_with_the_portable_bits() {
    use host_sim::lockstep::LANES;
    use kernel_cases::{MAX_BATCH_CELLS, check_batches};
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(|| {
            for k in available() {
                let (whole, stopped) = check_batches::<_, { LANES * MAX_BATCH_CELLS }, LANES>(k);
                eprintln!("{}: {whole} batches whole, {stopped} stopped", k.choice());
                assert!(whole > 50 && stopped > 20, "{}", k.choice());
            }
        })
        .unwrap()
        .join()
        .unwrap();
}

/// Instructions and scores (some driving the weights large) with one kernel: the weights'
/// bits after every update.
fn learn<K: Kernel>(kernel: K) -> Vec<u32> {
    let grid = Grid::<{ kernel_cases::CELLS }>::builtin(1).unwrap();
    let hyper = Hyper::new(Config::PAPER, 0.05, 20, 30).unwrap();
    let mut l: Box<Learner<{ kernel_cases::CELLS }, 256, XorShiftRng, K>> =
        Box::new(Learner::new(grid, hyper, XorShiftRng::seed_from_u64(5)));
    l.set_kernel(kernel);
    let mut bits = Vec::new();
    for i in 0..60usize {
        let (s, a) = ((i * 37) % grid.len(), Action::ALL[i % 5]);
        if i % 3 == 0 {
            l.instruct(s, a).unwrap();
        } else {
            l.score(s, a, if i % 2 == 0 { 4.0 } else { -4.0 }).unwrap();
        }
        bits.extend(l.weights().iter().map(|w| w.to_bits()));
        bits.extend(l.policy().pi(s).unwrap().iter().map(|p| p.to_bits()));
    }
    bits
}

#[test]
fn the_learner_learns_the_same_weights_with_every_kernel() {
    let want = learn(Portable);
    for k in available() {
        assert_eq!(learn(k), want, "{}", k.choice());
    }
}

#[test]
fn names_parse_and_unsupported_kernels_are_refused() {
    for c in Choice::ALL {
        match Choice::parse(c.name()) {
            Ok(parsed) => assert!(parsed == c && c.available()),
            Err(e) => assert!(e == KernelError::Unsupported(c) && !c.available()),
        }
    }
    assert!(matches!(
        Choice::parse("avx3"),
        Err(KernelError::Unknown(_))
    ));
    assert!(Choice::best().available());
    assert!(HostKernel::new(Choice::Portable).is_ok());
}

fn host_sim(kernel: &str, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
        .env("TUTELAGE_KERNEL", kernel)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn the_environment_variable_is_honoured_or_refused_in_one_line() {
    let out = host_sim("avx3", &["overview"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("TUTELAGE_KERNEL=\"avx3\" is not a kernel"),
        "{err}"
    );
    for c in Choice::ALL {
        let out = host_sim(c.name(), &["bench", "--json", "--quick"]);
        if c.available() {
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v["kernel"], c.name());
        } else {
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success());
            assert_eq!(err.trim_end().lines().count(), 1, "{err}");
            assert!(err.contains("this CPU lacks"), "{err}");
        }
    }
}
