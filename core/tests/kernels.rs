//! Every lane width of the core's block kernel gives the portable kernel's bits (see
//! `kernel_cases`). The kernels compiled for a CPU's vector units are checked by
//! `host-sim/tests/kernels.rs`.

#[allow(dead_code)]
mod kernel_cases;

use kernel_cases::check_against_portable;
use tutelage_core::kernel::Lanes;

#[test]
fn one_lane() {
    assert!(check_against_portable(Lanes::<1>) > 100);
}

#[test]
fn two_lanes() {
    check_against_portable(Lanes::<2>);
}

#[test]
fn three_lanes() {
    check_against_portable(Lanes::<3>);
}

#[test]
fn four_lanes() {
    check_against_portable(Lanes::<4>);
}

#[test]
fn eight_lanes() {
    check_against_portable(Lanes::<8>);
}

#[test]
fn sixteen_lanes() {
    check_against_portable(Lanes::<16>);
}

#[test]
fn thirty_two_lanes() {
    check_against_portable(Lanes::<32>);
}
