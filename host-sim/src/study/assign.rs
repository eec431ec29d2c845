//! Which conditions a participant teaches, and in which order.
//!
//! Participants are numbered from 0 in order of arrival. With [`Assignment::Arrival`]
//! participant `k` teaches one block, of condition `k mod n`: after every `n` arrivals each
//! condition has been given equally often. With [`Assignment::LatinSquare`] every participant
//! teaches every condition, one block each, in the order of row `k mod rows` of a balanced
//! (Williams) Latin square: each condition comes at each position equally often and follows
//! each other condition equally often, over `n` rows for an even `n` and `2n` rows (the square
//! and its mirror) for an odd one.

use super::config::Assignment;

/// The condition indices (into the study's conditions) participant `k` teaches, block by
/// block, when there are `n` conditions (`n >= 1`; for `n == 0` none).
pub fn blocks(assignment: Assignment, n: usize, k: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    match assignment {
        Assignment::Arrival => vec![k % n],
        Assignment::LatinSquare => {
            let rows = williams(n);
            rows[k % rows.len()].clone()
        }
    }
}

/// The rows of the balanced Latin square of `n` conditions: `n` rows for an even `n`, `2n`
/// for an odd one. Row `r` is `r` added (mod `n`) to `0, 1, n-1, 2, n-2, ...`.
pub fn williams(n: usize) -> Vec<Vec<usize>> {
    let first: Vec<usize> = (0..n)
        .map(|j| {
            if j % 2 == 1 {
                j.div_ceil(2)
            } else {
                (n - j / 2) % n
            }
        })
        .collect();
    let mut rows: Vec<Vec<usize>> = (0..n)
        .map(|r| first.iter().map(|c| (c + r) % n).collect())
        .collect();
    if n % 2 == 1 {
        let mirrored: Vec<Vec<usize>> = rows
            .iter()
            .map(|row| row.iter().rev().copied().collect())
            .collect();
        rows.extend(mirrored);
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each condition at each position equally often, and each ordered pair of conditions
    /// adjacent equally often.
    #[test]
    fn the_squares_are_balanced() {
        for n in 1..=7 {
            let rows = williams(n);
            assert_eq!(rows.len(), if n % 2 == 0 { n } else { 2 * n }, "{n}");
            for row in &rows {
                let mut sorted = row.clone();
                sorted.sort();
                assert_eq!(sorted, (0..n).collect::<Vec<_>>(), "{n}: {row:?}");
            }
            for pos in 0..n {
                let mut count = vec![0; n];
                rows.iter().for_each(|r| count[r[pos]] += 1);
                assert!(count.iter().all(|&c| c == rows.len() / n), "{n}: {count:?}");
            }
            let mut follows = vec![vec![0; n]; n];
            for r in &rows {
                for w in r.windows(2) {
                    follows[w[0]][w[1]] += 1;
                }
            }
            let per_pair = if n > 1 {
                rows.len() * (n - 1) / (n * (n - 1))
            } else {
                0
            };
            for (a, row) in follows.iter().enumerate() {
                for (b, &c) in row.iter().enumerate() {
                    assert_eq!(c, if a == b { 0 } else { per_pair }, "{n}: {a}->{b}");
                }
            }
        }
    }

    #[test]
    fn arrival_counterbalances() {
        let got: Vec<Vec<usize>> = (0..5).map(|k| blocks(Assignment::Arrival, 3, k)).collect();
        assert_eq!(got, [vec![0], vec![1], vec![2], vec![0], vec![1]]);
        assert_eq!(blocks(Assignment::LatinSquare, 2, 0), [0, 1]);
        assert_eq!(blocks(Assignment::LatinSquare, 2, 1), [1, 0]);
        assert_eq!(blocks(Assignment::LatinSquare, 2, 2), [0, 1]);
        assert!(blocks(Assignment::Arrival, 0, 0).is_empty());
    }
}
