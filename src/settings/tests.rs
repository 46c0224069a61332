//! Unit tests of the settings: the adapted temperature's search, the paper profile, the
//! flag syntax and its validation (field paths), and the repair's rules.

use super::*;

#[test]
fn adapted_temperature_hits_its_target_ess() {
    // a synthetic cost vector with a heavy tail, like a robot among collisions
    let costs: Vec<Real> = (0..500)
        .map(|i| {
            let x = i as Real;
            1e4 + 3.0 * x + if i % 7 == 0 { 5e3 } else { 0.0 }
        })
        .collect();
    for target in [5.0, 25.0, 100.0, 250.0] {
        let lam = temperature_for_ess(&costs, target, 1.0, &mut Vec::new());
        let best = costs.iter().copied().fold(Real::INFINITY, Real::min);
        let ess = ess_at(&costs, best, lam);
        assert!(
            (ess - target).abs() <= 0.1 * target,
            "target {target}: λ {lam} gives ESS {ess}"
        );
    }
    // equal costs: nothing to adapt to
    assert_eq!(
        temperature_for_ess(&[3.0; 10], 5.0, 0.7, &mut Vec::new()),
        0.7
    );
}

#[test]
fn paper_profile_is_the_reference_algorithm() {
    let p = DmbdSettings::paper();
    assert_eq!(p.temperature, Temperature::Fixed);
    assert!(p.clip.is_none() && p.collision_ramp == [1.0, 1.0] && p.is_paper());
    let mut s = DmbdSettings::default();
    s.apply(&DmbdFile {
        profile: Some(Profile::Paper),
        ..Default::default()
    });
    assert!(s.is_paper());
}

#[test]
fn collision_ramp_rises_geometrically() {
    let mut s = DmbdSettings::paper();
    s.collision_ramp = [1.0, 100.0];
    assert_eq!(s.collision_scale(0, 149), 1.0);
    assert!((s.collision_scale(74, 149) - 10.0).abs() < 1e-3);
    assert!((s.collision_scale(148, 149) - 100.0).abs() < 1e-2);
}

#[test]
fn deepened_rounds_double_per_deepen_rounds_in_a_row_up_to_the_schedule() {
    let r = |deepen| Repair {
        rounds: 30,
        steps: 30,
        deepen,
        ..Repair::default()
    };
    // off: every round at `steps`, whatever the streak
    assert!((0..10).all(|s| r(0).depth(s, 149) == 30));
    assert_eq!(r(0).max_round_steps(149), 30);
    // every round in a row doubles: 30, 60, 120, then the whole schedule
    let d1: Vec<usize> = (1..=5).map(|s| r(1).depth(s, 149)).collect();
    assert_eq!(d1, [30, 60, 120, 149, 149]);
    // every second round in a row
    let d2: Vec<usize> = (1..=6).map(|s| r(2).depth(s, 149)).collect();
    assert_eq!(d2, [30, 30, 60, 60, 120, 120]);
    // a robot that did not repair restarts from `steps`; a long streak does not overflow
    assert_eq!(r(1).depth(0, 149), 30);
    assert_eq!(r(1).depth(usize::MAX, 149), 149);
    assert_eq!(r(1).max_round_steps(149), 149);
    // a schedule shorter than `steps` bounds both
    assert_eq!(r(1).depth(3, 20), 20);
    assert_eq!(r(1).max_round_steps(20), 20);
    // the run: the schedule plus every round at its longest
    assert_eq!(r(0).max_run_steps(149), 149 + 30 * 30);
    assert_eq!(r(1).max_run_steps(149), 149 + 30 * 149);
}

#[test]
fn swept_repairs_reach_the_checks_resolution_only_when_asked() {
    let r = |swept, sweep_as_check| Repair {
        swept,
        sweep_as_check,
        ..Repair::default()
    };
    // off: exactly `swept`, whatever the check tests
    assert_eq!(r(3, false).swept_poses(8), 3);
    // on: the check's poses between two steps (substeps − 1) when they are more
    assert_eq!(r(3, true).swept_poses(8), 7);
    assert_eq!(r(3, true).swept_poses(5), 4);
    assert_eq!(r(3, true).swept_poses(2), 3);
    assert_eq!(r(3, true).swept_poses(1), 3);
    assert_eq!(r(3, true).swept_poses(0), 3);
    // never beyond the largest swept count, and never when sweeping is off
    assert_eq!(r(3, true).swept_poses(1000), MAX_SWEPT);
    assert_eq!(r(0, true).swept_poses(8), 0);
}

#[test]
fn the_repair_rounds_own_temperature_and_relax_are_read_and_checked() {
    let f =
        parse_flag("(repair: (rounds: 3, steps: 5, temperature: TargetEss(ess: 2.0)))").unwrap();
    let mut s = DmbdSettings::default();
    s.apply(&f);
    assert_eq!(
        s.repair.temperature,
        Some(Temperature::TargetEss {
            ess: 2.0,
            floor: false
        })
    );
    assert_eq!(s.validate(), Ok(()));
    // a bad target is named by its path under the repair block
    s.repair.temperature = Some(Temperature::TargetEss {
        ess: 0.5,
        floor: true,
    });
    assert_eq!(s.validate().unwrap_err().0, "repair.temperature.ess");
    // absent from a repair block (which replaces the profile's whole repair, the
    // `scale` profile's relax included): the main phase's rule, and no relaxing
    let f = parse_flag("(repair: (rounds: 30, steps: 30))").unwrap();
    let mut s = DmbdSettings::default();
    s.apply(&f);
    assert_eq!(s.repair.temperature, None);
    assert_eq!(s.repair.relax, 1.0);
    assert!(!s.repair.relax_in_the_way);
    s.repair.relax = 0.5;
    assert_eq!(s.validate().unwrap_err().0, "repair.relax");
    assert!(!s.repair.relax_in_contact);
    let f = parse_flag(
        "(repair: (rounds: 3, steps: 5, relax: 3.0, relax_in_the_way: true, relax_in_contact: true))",
    )
    .unwrap();
    let mut s = DmbdSettings::default();
    s.apply(&f);
    assert_eq!(
        (
            s.repair.relax,
            s.repair.relax_in_the_way,
            s.repair.relax_in_contact
        ),
        (3.0, true, true)
    );
    assert_eq!(s.validate(), Ok(()));
}

#[test]
fn deepening_counts_failed_checks_only_when_asked() {
    let r = |deepen_while_failing| Repair {
        rounds: 30,
        steps: 30,
        deepen: 2,
        deepen_while_failing,
        ..Repair::default()
    };
    // a robot that yields every other round: it repaired 1 round in a row, failed 5
    assert_eq!(r(false).deepening_rounds(1, 5), 1);
    assert_eq!(r(true).deepening_rounds(1, 5), 5);
    // so only with the option does it deepen: 30 → 120 after 5 failed checks
    assert_eq!(r(false).depth(r(false).deepening_rounds(1, 5), 149), 30);
    assert_eq!(r(true).depth(r(true).deepening_rounds(1, 5), 149), 120);
    // a robot that passes its check does not repair: 0 either way
    assert_eq!(r(true).deepening_rounds(0, 0), 0);
}

#[test]
fn repair_stalls_after_patience_checks_without_a_new_fewest() {
    let r = |patience| Repair {
        patience,
        ..Repair::default()
    };
    // off, or too few checks to judge
    assert!(!r(0).stalled(&[9, 9, 9, 9]));
    assert!(!r(3).stalled(&[9, 9, 9]));
    // still converging: a new fewest within the last three checks
    assert!(!r(3).stalled(&[50, 49, 48, 43, 47, 41]));
    assert!(!r(3).stalled(&[47, 50, 47, 39, 35, 37, 25]));
    // three checks in a row no better than the fewest before them (a tie is no progress)
    assert!(r(3).stalled(&[12, 8, 9, 8, 10]));
    assert!(r(2).stalled(&[5, 3, 4, 6]));
    assert!(!r(2).stalled(&[5, 3, 4, 2]));
    // the team restart reads the same rule with its own count, and needs full-depth rounds
    let q = |restart_stalled| Repair {
        steps: 4,
        restart_stalled,
        ..Repair::default()
    };
    assert!(q(2).restarts(&[5, 3, 4, 6]));
    assert!(!q(2).restarts(&[5, 3, 4, 2]));
    assert!(!q(0).restarts(&[9, 9, 9, 9]));
    assert_eq!(
        (q(0).max_round_steps(39), q(2).max_round_steps(39)),
        (4, 39)
    );
}

#[test]
fn the_multipliers_persistence_defaults_to_every_check_and_is_checked() {
    let f = parse_flag("(multipliers: (every: 5, growth: 2.0))").unwrap();
    let mut s = DmbdSettings::default();
    s.apply(&f);
    assert_eq!(s.multipliers.persist, 1);
    assert_eq!(s.validate(), Ok(()));
    let f = parse_flag("(multipliers: (every: 5, growth: 2.0, persist: 3))").unwrap();
    s.apply(&f);
    assert_eq!(s.multipliers.persist, 3);
    assert_eq!(s.validate(), Ok(()));
    s.multipliers.persist = 0;
    assert_eq!(s.validate().unwrap_err().0, "multipliers.persist");
}
