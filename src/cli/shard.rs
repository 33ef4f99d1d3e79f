//! Which share of a job this process does: `--shard K/N`, or, without it, what the scheduler
//! that started it says. A Slurm array job (`sbatch --array=1-8`) sets `SLURM_ARRAY_TASK_ID`,
//! `SLURM_ARRAY_TASK_COUNT` and `SLURM_ARRAY_TASK_MIN`; a Kubernetes Indexed Job sets
//! `JOB_COMPLETION_INDEX` (0-based) and the job's own spec sets `RAFSIM_SHARD_COUNT` to its
//! `completions` (Kubernetes does not pass the count on). Example job files: docs/scale-out.md.

use super::CliError;

/// `--shard K/N` with 1 <= K <= N.
pub fn parse(s: &str) -> Result<(u32, u32), CliError> {
    let bad = || CliError::input(format!("--shard `{s}`: expected K/N with 1 <= K <= N"));
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (u32, u32) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// The shard: the flag's, else Slurm's, else Kubernetes', else 1/1. `env` looks a variable up.
pub fn resolve(
    flag: Option<&str>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<(u32, u32), CliError> {
    if let Some(s) = flag {
        return parse(s);
    }
    let num = |name: &str| -> Result<Option<u32>, CliError> {
        env(name)
            .map(|v| {
                v.trim()
                    .parse::<u32>()
                    .map_err(|_| CliError::input(format!("{name}=`{v}`: not a whole number")))
            })
            .transpose()
    };
    if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
            CliError::input("SLURM_ARRAY_TASK_ID is set without SLURM_ARRAY_TASK_COUNT")
        })?;
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let k = id
            .checked_sub(min)
            .map(|k| k + 1)
            .filter(|&k| k >= 1 && k <= count);
        return k.map(|k| (k, count)).ok_or_else(|| {
            CliError::input(format!(
                "Slurm array task {id} (from {min}) is not one of {count} tasks: use a contiguous --array"
            ))
        });
    }
    if let Some(index) = num("JOB_COMPLETION_INDEX")? {
        let count = num("RAFSIM_SHARD_COUNT")?.ok_or_else(|| {
            CliError::input(
                "JOB_COMPLETION_INDEX is set without RAFSIM_SHARD_COUNT (the Job's completions)",
            )
        })?;
        if index >= count {
            return Err(CliError::input(format!(
                "JOB_COMPLETION_INDEX {index} is not below RAFSIM_SHARD_COUNT {count}"
            )));
        }
        return Ok((index + 1, count));
    }
    Ok((1, 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let v: Vec<(String, String)> = vars
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        move |k| v.iter().find(|(a, _)| a == k).map(|(_, b)| b.clone())
    }

    #[test]
    fn the_flag_then_slurm_then_kubernetes() {
        assert_eq!(resolve(None, &with(&[])).unwrap(), (1, 1));
        assert_eq!(
            resolve(Some("2/5"), &with(&[("JOB_COMPLETION_INDEX", "0")])).unwrap(),
            (2, 5)
        );
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ];
        assert_eq!(resolve(None, &with(&slurm)).unwrap(), (3, 4));
        // --array=0-3: ids from 0.
        let zero = [
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
        ];
        assert_eq!(resolve(None, &with(&zero)).unwrap(), (1, 4));
        let k8s = [("JOB_COMPLETION_INDEX", "7"), ("RAFSIM_SHARD_COUNT", "8")];
        assert_eq!(resolve(None, &with(&k8s)).unwrap(), (8, 8));
    }

    #[test]
    fn inconsistent_schedulers_are_input_errors() {
        for vars in [
            vec![("SLURM_ARRAY_TASK_ID", "3")],
            vec![
                ("SLURM_ARRAY_TASK_ID", "9"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ],
            vec![("JOB_COMPLETION_INDEX", "2")],
            vec![("JOB_COMPLETION_INDEX", "8"), ("RAFSIM_SHARD_COUNT", "8")],
            vec![("JOB_COMPLETION_INDEX", "x"), ("RAFSIM_SHARD_COUNT", "8")],
        ] {
            let e = resolve(None, &with(&vars)).unwrap_err();
            assert_eq!(e.code, 2, "{}", e.message);
        }
        assert!(resolve(Some("0/3"), &with(&[])).is_err());
        assert!(resolve(Some("4/3"), &with(&[])).is_err());
    }
}
