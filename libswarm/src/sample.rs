//! The checks a sample passes before libswarm publishes it (docs/CONTRACT.md): finite numbers,
//! counts in range, known flags; the parts the contract says are zero (padding, the neighbour
//! table past `count`) are zeroed. The header's `seq`, `source` and `publish_time_ns` are
//! stamped by the runtime's publisher, `sample_time_ns` is the caller's.

use swarm_runtime::wire::msg::{
    Command, Neighbors, Odometry, FLAG_ACTIVE, FLAG_FALLBACK_BRAKE, FLAG_FALLBACK_HOLD, FLAG_NO_COMMAND,
    NEIGHBOR_CAPACITY,
};

use crate::{Error, Result};

fn finite(v: &[f64; 2], what: &str) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::invalid(format!("{what} is [{}, {}]: must be finite (no NaN or infinity)", v[0], v[1])))
    }
}

/// A payload libswarm publishes: checked and tidied before it goes out.
pub(crate) trait Checked: Sized {
    fn check(self) -> Result<Self>;
}

impl Checked for Neighbors {
    fn check(mut self) -> Result<Self> {
        let n = self.count as usize;
        if n > NEIGHBOR_CAPACITY {
            return Err(Error::invalid(format!("neighbors count is {n}: at most {NEIGHBOR_CAPACITY}")));
        }
        for (k, r) in self.rel[..n].iter().enumerate() {
            finite(&r.p, &format!("neighbors rel[{k}].p"))?;
            finite(&r.v, &format!("neighbors rel[{k}].v"))?;
        }
        for r in &mut self.rel[n..] {
            *r = Default::default();
        }
        self.header._pad = 0;
        Ok(self)
    }
}

impl Checked for Odometry {
    fn check(mut self) -> Result<Self> {
        finite(&self.p_hat, "odometry p_hat")?;
        finite(&self.v_hat, "odometry v_hat")?;
        if self.flags & !FLAG_ACTIVE != 0 {
            return Err(Error::invalid(format!("odometry flags is {}: 0 or SWARM_FLAG_ACTIVE (1)", self.flags)));
        }
        self.header._pad = 0;
        self._pad = 0;
        Ok(self)
    }
}

impl Checked for Command {
    fn check(mut self) -> Result<Self> {
        finite(&self.a_c, "command a_c")?;
        finite(&self.v_c, "command v_c")?;
        if ![0, FLAG_FALLBACK_BRAKE, FLAG_FALLBACK_HOLD, FLAG_NO_COMMAND].contains(&self.flags) {
            return Err(Error::invalid(format!(
                "command flags is {}: 0, SWARM_FLAG_FALLBACK_BRAKE, SWARM_FLAG_FALLBACK_HOLD or SWARM_FLAG_NO_COMMAND",
                self.flags
            )));
        }
        self.header._pad = 0;
        self._pad = 0;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::NeighborRel;

    #[test]
    fn bad_numbers_counts_and_flags_are_refused_and_the_rest_is_zeroed() {
        let mut n = Neighbors { count: 1, ..Default::default() };
        n.rel[0] = NeighborRel { p: [1.0, 2.0], v: [0.0, 0.0] };
        n.rel[5] = NeighborRel { p: [9.0, 9.0], v: [9.0, 9.0] };
        let ok = n.check().unwrap();
        assert_eq!(ok.rel[5], NeighborRel::default());
        assert_eq!(ok.rel[0].p, [1.0, 2.0]);
        n.rel[0].v[1] = f64::NAN;
        assert!(n.check().unwrap_err().message.contains("rel[0].v"));
        n.rel[0].v[1] = 0.0;
        n.rel[5].p[0] = f64::NAN; // past count: not read, zeroed
        assert!(n.check().is_ok());
        n.count = 33;
        assert!(n.check().unwrap_err().message.contains("at most 32"));
        let o = Odometry { p_hat: [f64::INFINITY, 0.0], ..Default::default() };
        assert!(o.check().is_err());
        let o = Odometry { flags: 2, ..Default::default() };
        assert!(o.check().is_err());
        for f in [0, 4, 8, 16] {
            assert!(Command { flags: f, ..Default::default() }.check().is_ok());
        }
        for f in [1, 2, 12, 32] {
            assert!(Command { flags: f, ..Default::default() }.check().is_err(), "{f}");
        }
        assert!(Command { v_c: [0.0, f64::NEG_INFINITY], ..Default::default() }.check().is_err());
    }
}
