//! A run from a memory-mapped cache is the run from the same samples in memory, bit for bit:
//! the weights, the optimiser state and the run identity, so a run started from either source
//! resumes from the other (old runs were all started from memory).
#![allow(clippy::unwrap_used)]

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use candle_core::Tensor;
use lanecast_data::{CacheWriter, MappedCache, SampleCache, SampleConfig, Split};
use lanecast_model::{force_single_thread, Gimtp, GimtpConfig, LossConfig};
use lanecast_train::checkpoint::read_state;
use lanecast_train::trainer::files;
use lanecast_train::{train, CacheView, SampleSource, TrainEvent, TrainOptions};
use rand::seq::SliceRandom;
use rand::{rngs::StdRng, SeedableRng};

mod common;
use common::{scratch, simulated_minute};

/// A cache of every sample of one simulated minute, all three splits.
fn write_cache(dir: &Path) -> PathBuf {
    let path = dir.join("cache.bin");
    let mut writer = CacheWriter::create(&path, &SampleConfig::default()).expect("create");
    for s in simulated_minute(&dir.join("rec")) {
        writer.push(&s).expect("push");
    }
    writer.finish().expect("finish");
    path
}

/// `--max-samples 40` as `lanecast train` applies it: a seeded shuffle, then the first ones.
fn cap<T>(mut items: Vec<T>) -> Vec<T> {
    items.shuffle(&mut StdRng::seed_from_u64(3));
    items.truncate(40);
    items
}

fn options(out_dir: PathBuf, epochs: usize, resume: bool) -> TrainOptions {
    TrainOptions {
        epochs,
        batch_size: 8,
        loss: LossConfig { mse_warmup_epochs: 1, ..LossConfig::default() },
        samples_per_epoch: Some(24),
        out_dir,
        resume,
        ..Default::default()
    }
}

fn run(train_set: &impl SampleSource, val: &impl SampleSource, opts: &TrainOptions) {
    let mut quiet = |_: TrainEvent| ControlFlow::Continue(());
    train(&GimtpConfig::small(), train_set, val, opts, &mut quiet).expect("train");
}

/// What a run leaves that must not depend on the source, bit for bit: the resume state
/// (parameters, moments, schedule, best score, identity, feature statistics) and the weights
/// of the last and the best epoch. (The files themselves differ: their metadata is a hash map.)
fn outputs(dir: &Path) -> Vec<(String, Vec<u32>)> {
    let bits =
        |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|v| v.to_bits()).collect();
    let loaded = read_state(&dir.join(files::STATE)).unwrap();
    let text = format!("{:?} {:?} {:?}", loaded.state, loaded.stats, loaded.provenance);
    let mut out = vec![(text, Vec::new())];
    for (kind, tensors) in [("param", &loaded.params), ("moment", &loaded.moments)] {
        out.extend(tensors.iter().map(|(name, t)| (format!("{kind} {name}"), bits(t))));
    }
    for file in [files::LAST, files::BEST] {
        let model = Gimtp::from_file(dir.join(file)).unwrap();
        out.extend(model.named_parameters().iter().map(|(name, t)| (format!("{file} {name}"), bits(t))));
    }
    out.sort();
    out
}

#[test]
fn a_mapped_cache_trains_exactly_like_the_samples_in_memory() {
    force_single_thread();
    let dir = scratch("mapped");
    let path = write_cache(&dir);
    let all = SampleCache::read(&path).expect("read").samples;
    let of = |k: Split| all.iter().filter(|s| s.split == k).cloned().collect::<Vec<_>>();
    let (memory_train, memory_val) = (cap(of(Split::Train)), of(Split::Val));
    let cache = MappedCache::open(&path).expect("open");
    let mapped_train = CacheView::new(&cache, cap(cache.indices(Split::Train).unwrap()));
    let mapped_val = CacheView::new(&cache, cache.indices(Split::Val).unwrap());
    assert!(!cache.indices(Split::Test).unwrap().is_empty(), "the views skip records");
    assert_eq!((mapped_train.len(), mapped_val.len()), (memory_train.len(), memory_val.len()));
    assert!(memory_train.len() == 40 && !memory_val.is_empty(), "{} val", memory_val.len());

    let (memory, mapped) = (dir.join("memory"), dir.join("mapped"));
    run(&memory_train, &memory_val, &options(memory.clone(), 1, false));
    run(&mapped_train, &mapped_val, &options(mapped.clone(), 1, false));
    let identity = |d: &Path| read_state(&d.join(files::STATE)).unwrap().state.run;
    assert_eq!(identity(&memory), identity(&mapped), "the same data fingerprint");
    assert!(outputs(&memory) == outputs(&mapped), "the same weights, moments and best score, bit for bit");

    // Each run resumes from the other source and they stay the same, into the NLL stage.
    run(&mapped_train, &mapped_val, &options(memory.clone(), 2, true));
    run(&memory_train, &memory_val, &options(mapped.clone(), 2, true));
    assert_eq!(read_state(&memory.join(files::STATE)).unwrap().state.epochs_done, 2);
    assert!(outputs(&memory) == outputs(&mapped), "the same after a resume from the other source");
    let _ = std::fs::remove_dir_all(&dir);
}
