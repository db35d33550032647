//! The shard of a Slurm job-array task, read from the environment Slurm gives it.
//!
//! A task of `sbatch --array=A-B[:S]` gets `SLURM_ARRAY_TASK_ID` (its index, from A to B
//! by S), `SLURM_ARRAY_TASK_MIN` (A), `SLURM_ARRAY_TASK_MAX`, `SLURM_ARRAY_TASK_STEP`
//! and `SLURM_ARRAY_TASK_COUNT`. The indices need not start at 0 or 1, so the shard is
//! the task's place in the array, `(ID − MIN)/STEP + 1` of `COUNT`, never the index
//! itself. An array whose indices are not one arithmetic range (`--array=1,6-7,12`) has
//! no such place and is refused.

use std::fmt;

/// One task's place in its job array: shard `index` (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArrayTask {
    pub index: usize,
    pub count: usize,
    task_id: u64,
    min: u64,
    max: u64,
    step: u64,
}

impl fmt::Display for ArrayTask {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Slurm array task {} of {}-{}",
            self.task_id, self.min, self.max
        )?;
        if self.step != 1 {
            write!(f, ":{}", self.step)?;
        }
        Ok(())
    }
}

const ID: &str = "SLURM_ARRAY_TASK_ID";
const COUNT: &str = "SLURM_ARRAY_TASK_COUNT";
const MIN: &str = "SLURM_ARRAY_TASK_MIN";
const MAX: &str = "SLURM_ARRAY_TASK_MAX";
const STEP: &str = "SLURM_ARRAY_TASK_STEP";

/// The array task this process runs as, from `var` (the environment, or a map in tests):
/// `Ok(None)` outside a job array, an error naming the variables when they are
/// incomplete, malformed or describe an array that is not one range.
pub fn array_task(var: impl Fn(&str) -> Option<String>) -> Result<Option<ArrayTask>, String> {
    let Some(id_text) = var(ID) else {
        return Ok(None);
    };
    let number = |name: &str, default: Option<u64>| -> Result<u64, String> {
        match var(name) {
            Some(text) => text
                .trim()
                .parse::<u64>()
                .map_err(|_| format!("{name}=`{text}` is not a whole number")),
            None => default.ok_or_else(|| {
                format!("{ID}={id_text} is set but {name} is not: cannot tell the task's shard")
            }),
        }
    };
    let task_id = number(ID, None)?;
    let count = number(COUNT, None)?;
    let min = number(MIN, None)?;
    let max = number(MAX, None)?;
    let step = number(STEP, Some(1))?;
    let listing =
        format!("{ID}={task_id}, {MIN}={min}, {MAX}={max}, {STEP}={step}, {COUNT}={count}");
    if step == 0 || count == 0 || min > max || task_id < min || task_id > max {
        return Err(format!("inconsistent Slurm array: {listing}"));
    }
    let range_count = (max - min) / step + 1;
    if (max - min) % step != 0 || range_count != count || (task_id - min) % step != 0 {
        return Err(format!(
            "the Slurm array is not one range A-B[:S] ({listing}), so a task has no shard \
             number: submit it with --array=0-{}, or give --shard K/N",
            count.saturating_sub(1)
        ));
    }
    let as_usize = |v: u64| usize::try_from(v).map_err(|_| format!("{listing}: too large"));
    Ok(Some(ArrayTask {
        index: as_usize((task_id - min) / step + 1)?,
        count: as_usize(count)?,
        task_id,
        min,
        max,
        step,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn task(vars: &[(&str, &str)]) -> Result<Option<ArrayTask>, String> {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        array_task(|name| map.get(name).cloned())
    }

    fn array(id: u64, min: u64, max: u64, step: Option<u64>, count: u64) -> Vec<(String, String)> {
        let mut vars = vec![
            (ID.to_string(), id.to_string()),
            (MIN.to_string(), min.to_string()),
            (MAX.to_string(), max.to_string()),
            (COUNT.to_string(), count.to_string()),
        ];
        if let Some(step) = step {
            vars.push((STEP.to_string(), step.to_string()));
        }
        vars
    }

    fn shard(vars: Vec<(String, String)>) -> Result<Option<(usize, usize)>, String> {
        let refs: Vec<(&str, &str)> = vars.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        task(&refs).map(|t| t.map(|t| (t.index, t.count)))
    }

    #[test]
    fn outside_an_array_there_is_no_shard() {
        assert_eq!(task(&[]), Ok(None));
        assert_eq!(task(&[("SLURM_JOB_ID", "17")]), Ok(None));
    }

    #[test]
    fn the_shard_is_the_place_in_the_array_not_the_index() {
        // --array=0-3 and --array=1-4 give shards 1..4 alike.
        for k in 0..4 {
            assert_eq!(
                shard(array(k, 0, 3, Some(1), 4)),
                Ok(Some((k as usize + 1, 4)))
            );
            assert_eq!(
                shard(array(k + 1, 1, 4, None, 4)),
                Ok(Some((k as usize + 1, 4)))
            );
        }
        // --array=10-13 (an offset) and --array=1-7:2 (a step).
        assert_eq!(shard(array(12, 10, 13, Some(1), 4)), Ok(Some((3, 4))));
        assert_eq!(shard(array(5, 1, 7, Some(2), 4)), Ok(Some((3, 4))));
        // One task.
        assert_eq!(shard(array(7, 7, 7, Some(1), 1)), Ok(Some((1, 1))));
    }

    #[test]
    fn an_array_that_is_not_one_range_is_refused() {
        // --array=1,6-7,12: four tasks between 1 and 12.
        let err = shard(array(6, 1, 12, Some(1), 4)).unwrap_err();
        assert!(
            err.contains("not one range") && err.contains("--shard"),
            "{err}"
        );
        // A task off the step.
        assert!(shard(array(2, 1, 7, Some(2), 4)).is_err());
    }

    #[test]
    fn incomplete_or_malformed_variables_are_named() {
        let err = task(&[(ID, "3")]).unwrap_err();
        assert!(err.contains(COUNT), "{err}");
        let mut vars = array(3, 0, 3, None, 4);
        vars[0].1 = "three".into();
        let err = shard(vars).unwrap_err();
        assert!(err.contains("`three`"), "{err}");
        assert!(shard(array(5, 0, 3, None, 4)).is_err());
        assert!(shard(array(1, 0, 3, Some(0), 4)).is_err());
    }

    #[test]
    fn the_task_says_where_its_shard_comes_from() {
        let t = task(&[(ID, "5"), (MIN, "1"), (MAX, "7"), (STEP, "2"), (COUNT, "4")])
            .unwrap()
            .unwrap();
        assert_eq!(t.to_string(), "Slurm array task 5 of 1-7:2");
    }
}
