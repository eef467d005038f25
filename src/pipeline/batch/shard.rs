//! Sharding: which jobs of a batch one of N processes (a Slurm array task, say) runs.
//!
//! Every shard computes the same assignment from the job list alone: jobs are taken from
//! the most to the least costly (estimated sample bytes; ties by a hash of the job key, then
//! the key) and each goes to the shard with the least cost so far (ties: the lowest index).
//! This is Graham's longest-processing-time rule (Graham 1969, "Bounds on multiprocessing
//! timing anomalies"): the busiest shard gets at most 4/3 of the optimal makespan, where a
//! plain hash of the key can give one shard several of the largest scans. Every job lands
//! in exactly one shard, so the shards' union is the batch and they are pairwise disjoint.
//! The assignment changes when the job list does; resuming reads every shard's results,
//! so a job done under one sharding is not redone under another.

/// One of `count` shards, `index` in `1..=count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based.
    pub index: usize,
    /// At least 1.
    pub count: usize,
}

impl Shard {
    /// `K/N` as the command takes it.
    ///
    /// # Errors
    /// A message when it is not two integers with 1 <= K <= N.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (k, n) =
            text.split_once('/').ok_or_else(|| format!("expected K/N (like 2/8), found {text:?}"))?;
        let (Ok(index), Ok(count)) = (k.trim().parse::<usize>(), n.trim().parse::<usize>()) else {
            return Err(format!("expected K/N with whole numbers (like 2/8), found {text:?}"));
        };
        if count == 0 || index == 0 || index > count {
            return Err(format!("a shard K/N needs 1 <= K <= N, found {text:?}"));
        }
        Ok(Shard { index, count })
    }

    /// The shard of a Slurm array task, from the values of `SLURM_ARRAY_TASK_ID`,
    /// `SLURM_ARRAY_TASK_MIN`, `SLURM_ARRAY_TASK_COUNT` and `SLURM_ARRAY_TASK_STEP` (1 when
    /// unset): task `MIN + STEP * (K - 1)` is shard K of COUNT. `None` when not in an array.
    ///
    /// # Errors
    /// A message when the values are not numbers or the task is not on the array's grid
    /// (an array given as a list such as `--array=1,5,9` has no step that says where a task
    /// lies: use a range).
    pub fn from_slurm(
        id: Option<&str>,
        min: Option<&str>,
        count: Option<&str>,
        step: Option<&str>,
    ) -> Result<Option<Shard>, String> {
        let Some(id) = id else { return Ok(None) };
        let number = |name: &str, v: Option<&str>| -> Result<usize, String> {
            let v = v.ok_or_else(|| format!("SLURM_ARRAY_TASK_ID is set but {name} is not"))?;
            v.trim().parse::<usize>().map_err(|_| format!("{name} is {v:?}, not a whole number"))
        };
        let id = number("SLURM_ARRAY_TASK_ID", Some(id))?;
        let min = number("SLURM_ARRAY_TASK_MIN", min)?;
        let count = number("SLURM_ARRAY_TASK_COUNT", count)?;
        let step = match step {
            Some(s) => number("SLURM_ARRAY_TASK_STEP", Some(s))?.max(1),
            None => 1,
        };
        let offset = id
            .checked_sub(min)
            .ok_or_else(|| format!("array task {id} is below the array's first, {min}"))?;
        if offset % step != 0 || offset / step >= count || count == 0 {
            return Err(format!(
                "array task {id} is not one of {count} tasks from {min} in steps of {step}; give the array as a range such as 0-{}",
                count.saturating_sub(1)
            ));
        }
        Ok(Some(Shard { index: offset / step + 1, count }))
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The shard (0-based) of each job, given each job's key and cost.
pub fn assign(jobs: &[(&str, u64)], count: usize) -> Vec<usize> {
    let count = count.max(1);
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by(|&a, &b| {
        let (ka, ca) = jobs[a];
        let (kb, cb) = jobs[b];
        cb.cmp(&ca).then(key_hash(ka).cmp(&key_hash(kb))).then(ka.cmp(kb))
    });
    let mut load = vec![0u128; count];
    let mut shard = vec![0; jobs.len()];
    for i in order {
        let least = (0..count).min_by_key(|&s| (load[s], s)).unwrap_or(0);
        load[least] += u128::from(jobs[i].1.max(1));
        shard[i] = least;
    }
    shard
}

/// A stable 64-bit hash of a key (FNV-1a, Fowler, Noll and Vo): the same on every machine
/// and Rust version, unlike the standard library's hasher.
pub fn key_hash(key: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in key.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_job_once_and_balance() {
        let keys: Vec<String> = (0..50).map(|i| format!("patient{i}/ct")).collect();
        let jobs: Vec<(&str, u64)> =
            keys.iter().enumerate().map(|(i, k)| (k.as_str(), 1000 + (i as u64 * 7919) % 5000)).collect();
        for n in 1..=7 {
            let a = assign(&jobs, n);
            assert_eq!(a, assign(&jobs, n), "deterministic");
            assert!(a.iter().all(|&s| s < n));
            let mut load = vec![0u64; n];
            for (i, &s) in a.iter().enumerate() {
                load[s] += jobs[i].1;
            }
            let (lo, hi) = (load.iter().min().unwrap(), load.iter().max().unwrap());
            assert!(hi - lo <= 6000, "n = {n}: {load:?}");
        }
    }

    #[test]
    fn slurm_variables_give_the_shard() {
        let s = |id, min, count, step| Shard::from_slurm(Some(id), Some(min), Some(count), step);
        assert_eq!(s("0", "0", "4", None), Ok(Some(Shard { index: 1, count: 4 })));
        assert_eq!(s("7", "4", "4", None), Ok(Some(Shard { index: 4, count: 4 })));
        assert_eq!(s("5", "1", "4", Some("2")), Ok(Some(Shard { index: 3, count: 4 })));
        assert!(s("8", "4", "4", None).is_err());
        assert!(s("2", "1", "4", Some("2")).is_err());
        assert!(s("x", "0", "4", None).is_err());
        assert_eq!(Shard::from_slurm(None, None, None, None), Ok(None));
        assert!(Shard::from_slurm(Some("3"), None, Some("4"), None).is_err());
    }

    #[test]
    fn shard_text_parses() {
        assert_eq!(Shard::parse("2/8"), Ok(Shard { index: 2, count: 8 }));
        assert!(Shard::parse("0/8").is_err());
        assert!(Shard::parse("9/8").is_err());
        assert!(Shard::parse("8").is_err());
    }
}
