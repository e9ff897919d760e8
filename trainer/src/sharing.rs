//! Which network drives which agent slot of a batch, and the rollout step of several
//! networks over one batch.
//!
//! With one shared network (the proposed method) every slot belongs to network 0. With
//! individual policies, slot `a = env * usvs + i` (the batch's slot order, see
//! `portpilot_sim::batch`) belongs to network `i mod nets`: USV `i` of every world is
//! driven by network `i`, and only those slots' experience ever reaches it (the
//! rollout's sequences `s = c N + a` are partitioned the same way, [`SlotPartition::sequences`]).
//! The wrap-around only matters for worlds with more USVs than networks (the
//! generalisation suites at evaluation); training always has `usvs <= nets`.

use crate::config::PolicySharing;
use crate::net::{Dims, ParamArena, StepWorkspace};

/// The agent slots each network drives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlotPartition {
    /// `groups[k]`: the slots network `k` drives, ascending.
    groups: Vec<Vec<usize>>,
    /// `net_of[a]`: the network that drives slot `a`.
    net_of: Vec<usize>,
}

impl SlotPartition {
    /// The partition of `n_envs` worlds with `usvs` slots each over `nets` networks
    /// (`Shared` ignores `nets`: one network, every slot).
    pub fn new(sharing: PolicySharing, nets: usize, n_envs: usize, usvs: usize) -> Self {
        let agents = n_envs * usvs;
        match sharing {
            PolicySharing::Shared => Self {
                groups: vec![(0..agents).collect()],
                net_of: vec![0; agents],
            },
            PolicySharing::Individual => {
                let nets = nets.max(1);
                let usvs = usvs.max(1);
                let net_of: Vec<usize> = (0..agents).map(|a| (a % usvs) % nets).collect();
                let mut groups = vec![Vec::new(); nets];
                for (a, &k) in net_of.iter().enumerate() {
                    groups[k].push(a);
                }
                Self { groups, net_of }
            }
        }
    }

    /// Networks (groups, some possibly empty).
    pub fn networks(&self) -> usize {
        self.groups.len()
    }

    /// Agent slots.
    pub fn agents(&self) -> usize {
        self.net_of.len()
    }

    /// The slots network `k` drives, ascending (empty past the last network).
    pub fn slots(&self, k: usize) -> &[usize] {
        self.groups.get(k).map_or(&[], Vec::as_slice)
    }

    /// The network that drives slot `a`.
    ///
    /// # Panics
    ///
    /// If `a` is not a slot.
    pub fn net_of(&self, a: usize) -> usize {
        self.net_of[a]
    }

    /// Whether network 0 drives every slot, in order.
    pub fn is_shared(&self) -> bool {
        self.groups.len() == 1
    }

    /// The rollout sequences of network `k`'s slots, ascending, for a rollout of `chunks`
    /// sequences per slot (`C = T / L`): `s = c N + a` for every chunk `c` and every slot
    /// `a` of the network.
    pub fn sequences(&self, k: usize, chunks: usize) -> Vec<usize> {
        let n = self.agents();
        let slots = self.slots(k);
        let mut v = Vec::with_capacity(chunks * slots.len());
        for c in 0..chunks {
            v.extend(slots.iter().map(|&a| c * n + a));
        }
        v
    }
}

/// One network's share of a [`PartitionedStep`]: its workspace and its slots' inputs
/// and states gathered contiguously.
#[derive(Debug, Clone)]
struct NetStep {
    ws: StepWorkspace,
    /// `[Bk, I0]`.
    obs: Vec<f32>,
    /// `[Bk, H]`.
    h: Vec<f32>,
    /// `[Bk, H]`.
    c: Vec<f32>,
}

/// The single-step rollout kernel of several networks over one batch, each on its own
/// slots; with a shared partition exactly [`StepWorkspace::step`] over every slot.
/// Allocation-free after construction.
#[derive(Debug, Clone)]
pub struct PartitionedStep {
    part: SlotPartition,
    dims: Dims,
    nets: Vec<NetStep>,
    /// `[agents, A]` means, in slot order.
    mean: Vec<f32>,
    /// `[agents]` values, in slot order.
    value: Vec<f32>,
}

impl PartitionedStep {
    /// Workspaces for the networks of `part`, all of dimensions `dims`.
    pub fn new(dims: Dims, part: SlotPartition) -> Self {
        let nets = (0..part.networks())
            .map(|k| {
                let b = part.slots(k).len();
                NetStep {
                    ws: StepWorkspace::new(dims, b),
                    obs: vec![0.0; b * dims.i0],
                    h: vec![0.0; b * dims.h],
                    c: vec![0.0; b * dims.h],
                }
            })
            .collect();
        let agents = part.agents();
        Self {
            mean: vec![0.0; agents * dims.a],
            value: vec![0.0; agents],
            part,
            dims,
            nets,
        }
    }

    /// The partition.
    pub fn partition(&self) -> &SlotPartition {
        &self.part
    }

    /// One step of every slot with its network `params[net_of(a)]`: `obs [agents, I0]`,
    /// `h`, `c` `[agents, H]` read and replaced by the new state. Returns
    /// `(mean [agents, A], value [agents])` in slot order.
    ///
    /// # Panics
    ///
    /// If `params` has fewer networks than the partition, or a slice's length does not
    /// match the slots and dimensions.
    pub fn step(
        &mut self,
        params: &[ParamArena],
        obs: &[f32],
        h: &mut [f32],
        c: &mut [f32],
    ) -> (&[f32], &[f32]) {
        assert!(
            params.len() >= self.nets.len(),
            "fewer networks than the partition"
        );
        if self.part.is_shared() {
            return self.nets[0].ws.step(&params[0], obs, h, c);
        }
        let (i0, hd, ad) = (self.dims.i0, self.dims.h, self.dims.a);
        for (k, net) in self.nets.iter_mut().enumerate() {
            let slots = self.part.slots(k);
            if slots.is_empty() {
                continue;
            }
            for (j, &a) in slots.iter().enumerate() {
                net.obs[j * i0..(j + 1) * i0].copy_from_slice(&obs[a * i0..(a + 1) * i0]);
                net.h[j * hd..(j + 1) * hd].copy_from_slice(&h[a * hd..(a + 1) * hd]);
                net.c[j * hd..(j + 1) * hd].copy_from_slice(&c[a * hd..(a + 1) * hd]);
            }
            let (mean, value) = net.ws.step(&params[k], &net.obs, &mut net.h, &mut net.c);
            for (j, &a) in slots.iter().enumerate() {
                self.mean[a * ad..(a + 1) * ad].copy_from_slice(&mean[j * ad..(j + 1) * ad]);
                self.value[a] = value[j];
            }
            for (j, &a) in slots.iter().enumerate() {
                h[a * hd..(a + 1) * hd].copy_from_slice(&net.h[j * hd..(j + 1) * hd]);
                c[a * hd..(a + 1) * hd].copy_from_slice(&net.c[j * hd..(j + 1) * hd]);
            }
        }
        (&self.mean, &self.value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use portpilot_protocol::policy::Architecture;
    use portpilot_protocol::{ACTION_DIM, OBS_DIM};

    #[test]
    fn individual_slots_go_to_their_usvs_network_and_shared_to_one() {
        let p = SlotPartition::new(PolicySharing::Individual, 2, 3, 2);
        assert_eq!(p.networks(), 2);
        assert_eq!(p.slots(0), &[0, 2, 4]);
        assert_eq!(p.slots(1), &[1, 3, 5]);
        assert_eq!(p.sequences(1, 2), vec![1, 3, 5, 7, 9, 11]);
        // Stage 1 worlds (one USV) under four networks: only network 0 has slots.
        let p = SlotPartition::new(PolicySharing::Individual, 4, 8, 1);
        assert_eq!(p.slots(0).len(), 8);
        assert!((1..4).all(|k| p.slots(k).is_empty()));
        // More USVs than networks wrap around.
        let p = SlotPartition::new(PolicySharing::Individual, 4, 1, 6);
        assert_eq!((p.net_of(4), p.net_of(5)), (0, 1));
        let s = SlotPartition::new(PolicySharing::Shared, 4, 3, 2);
        assert!(s.is_shared());
        assert_eq!(s.sequences(0, 2), (0..12).collect::<Vec<_>>());
    }

    /// The update of network 0 over its sequences never reads slot 1's experience: with
    /// every value of slot 1 poisoned by NaN it stays finite (and moves), while an update
    /// over the whole rollout is poisoned.
    #[test]
    fn a_networks_update_reads_only_its_own_slots_experience() {
        use crate::adam::{Adam, AdamConfig};
        use crate::ppo::{LossConfig, Rollout, Updater, compute_gae};
        let arch = Architecture::new(OBS_DIM as u32, 8, 8, [8, 8], ACTION_DIM as u32);
        let d = ParamArena::init(&arch, 1).dims();
        let (n_envs, usvs, l, t) = (3, 2, 4, 8);
        let n = n_envs * usvs;
        let mut r = Rollout::new(t, n, l, d.h);
        let wave = |k: usize, s: f32| ((k * 7919 % 1013) as f32 / 506.5 - 1.0) * s;
        for (k, v) in r.obs.iter_mut().enumerate() {
            *v = wave(k, 1.0);
        }
        for (k, v) in r.actions.iter_mut().enumerate() {
            *v = wave(k + 3, 0.8);
        }
        for k in 0..t * n {
            r.valid[k] = true;
            r.first[k] = k < n;
            r.rewards[k] = wave(k + 5, 0.1);
            r.values[k] = wave(k + 9, 0.3);
            r.logp[k] = wave(k + 11, 0.5) - 2.0;
        }
        compute_gae(&mut r, 0.99, 0.95);
        let part = SlotPartition::new(PolicySharing::Individual, 2, n_envs, usvs);
        for &a in part.slots(1) {
            for k in 0..t {
                let i = k * n + a;
                r.obs[i * OBS_DIM..(i + 1) * OBS_DIM].fill(f32::NAN);
                r.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM].fill(f32::NAN);
                r.logp[i] = f32::NAN;
                r.values[i] = f32::NAN;
                r.adv[i] = f32::NAN;
                r.returns[i] = f32::NAN;
            }
            for c in 0..t / l {
                r.h0[(c * n + a) * d.h..(c * n + a + 1) * d.h].fill(f32::NAN);
                r.c0[(c * n + a) * d.h..(c * n + a + 1) * d.h].fill(f32::NAN);
            }
        }
        let loss = LossConfig {
            clip: 0.2,
            clip_value_loss: true,
            vf_coef: 0.5,
            ent_coef: 0.005,
            norm_adv: true,
            imitation_coef: 0.0,
        };
        let before = ParamArena::init(&arch, 1);
        let run = |ids: Option<&[usize]>| {
            let mut p = before.clone();
            let mut adam = Adam::new(p.as_slice().len(), AdamConfig::default());
            let mut up = Updater::new(&p, 1, 2, l);
            let st = match ids {
                Some(ids) => {
                    up.update_sequences(&mut p, &mut adam, &r, ids, &loss, 2, 1e-3, 0.5, |_| {})
                }
                None => up.update(&mut p, &mut adam, &r, &loss, 2, 1e-3, 0.5, |_| {}),
            };
            (p, st)
        };
        let own = part.sequences(0, t / l);
        assert!(own.iter().all(|s| s % n % usvs == 0));
        let (p, st) = run(Some(&own));
        assert_eq!(st.minibatches, 2 * 3);
        assert!(
            p.as_slice().iter().all(|x| x.is_finite()),
            "slot 1 leaked in"
        );
        assert_ne!(p.as_slice(), before.as_slice());
        // Over every slot the poison is read: the update stops at it rather than apply
        // a non-finite step, and says so.
        let (q, st) = run(None);
        assert!(st.non_finite.is_some(), "the poison is inert");
        assert!(q.as_slice().iter().all(|x| x.is_finite()));
    }

    #[test]
    fn each_slot_is_stepped_by_its_own_network_with_its_own_state() {
        let arch = Architecture::new(OBS_DIM as u32, 8, 8, [8, 8], ACTION_DIM as u32);
        let nets = [ParamArena::init(&arch, 1), ParamArena::init(&arch, 2)];
        let d = nets[0].dims();
        let (n_envs, usvs) = (3, 2);
        let agents = n_envs * usvs;
        let obs: Vec<f32> = (0..agents * OBS_DIM)
            .map(|k| ((k * 37) % 101) as f32 / 50.0 - 1.0)
            .collect();
        let h0: Vec<f32> = (0..agents * d.h).map(|k| (k % 7) as f32 * 0.1).collect();
        let c0: Vec<f32> = (0..agents * d.h).map(|k| (k % 5) as f32 * 0.1).collect();
        let part = SlotPartition::new(PolicySharing::Individual, 2, n_envs, usvs);
        let mut step = PartitionedStep::new(d, part);
        let (mut h, mut c) = (h0.clone(), c0.clone());
        let (mean, value) = step.step(&nets, &obs, &mut h, &mut c);
        let (mean, value) = (mean.to_vec(), value.to_vec());
        for a in 0..agents {
            let k = a % usvs;
            let mut ws = StepWorkspace::new(d, 1);
            let (mut h1, mut c1) = (
                h0[a * d.h..(a + 1) * d.h].to_vec(),
                c0[a * d.h..(a + 1) * d.h].to_vec(),
            );
            let (m1, v1) = ws.step(
                &nets[k],
                &obs[a * OBS_DIM..(a + 1) * OBS_DIM],
                &mut h1,
                &mut c1,
            );
            // Batch sizes may change the products' summation order: equal to rounding.
            let close = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-5);
            assert!(close(&mean[a * d.a..(a + 1) * d.a], m1), "slot {a} mean");
            assert!(close(&value[a..a + 1], v1), "slot {a} value");
            assert!(close(&h[a * d.h..(a + 1) * d.h], &h1), "slot {a} h");
            assert!(close(&c[a * d.h..(a + 1) * d.h], &c1), "slot {a} c");
            // And not what the other network would have computed.
            let other = &nets[1 - k];
            let (mut h2, mut c2) = (
                h0[a * d.h..(a + 1) * d.h].to_vec(),
                c0[a * d.h..(a + 1) * d.h].to_vec(),
            );
            let (m2, _) = ws.step(
                other,
                &obs[a * OBS_DIM..(a + 1) * OBS_DIM],
                &mut h2,
                &mut c2,
            );
            assert!(
                !close(&mean[a * d.a..(a + 1) * d.a], m2),
                "slot {a} used the other net"
            );
        }
    }
}
