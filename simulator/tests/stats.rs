//! Prints the measured statistics of every scenario (run with
//! `--nocapture`; the README's table comes from here).

use crate::common;

use gazecal_simulator::Scenario;

#[test]
fn print_statistics() {
    for sc in Scenario::ALL {
        let seeds: &[u64] = if sc.is_conversation() {
            &[1, 2, 3]
        } else {
            &[1, 2, 3, 4, 5, 6]
        };
        let mut sums = [0.0; 4];
        for &seed in seeds {
            let run = common::run(sc, seed, None);
            let row = [
                common::ang_err(&run.records),
                common::aversion_share(&run.records),
                common::listener_at_speaker(&run.records).0,
                common::window_share(&run).0,
            ];
            println!(
                "{:15} seed {seed}: angErr {:5.2}°  aversion {:.3}  listener@speaker {:.3}  window {:.3}",
                sc.name(),
                row[0],
                row[1],
                row[2],
                row[3]
            );
            for (s, v) in sums.iter_mut().zip(row) {
                *s += v / seeds.len() as f64;
            }
        }
        println!(
            "{:15} MEAN {seeds:?}: angErr {:5.2}°  aversion {:.3}  listener@speaker {:.3}  window {:.3}",
            sc.name(),
            sums[0],
            sums[1],
            sums[2],
            sums[3]
        );
    }
}
