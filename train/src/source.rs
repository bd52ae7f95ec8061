//! Where [`crate::train`] and [`crate::evaluate`] take their samples from: a slice in memory,
//! or records of a memory-mapped cache decoded when a batch needs them, so a corpus larger than
//! memory trains with only a batch of it decoded at a time.

use std::borrow::Cow;

use lanecast_data::{DataError, MappedCache, Sample};

/// An indexed set of samples. Both implementations give the same samples in the same order
/// for the same data, so a run is the same, bit for bit, whichever one it reads.
pub trait SampleSource: Sync {
    fn len(&self) -> usize;

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sample `i`, for `i < self.len()` (an index past the end may panic, as a slice's does):
    /// borrowed from memory, or decoded from a cache, where a bad record is an error naming the
    /// file and the record.
    fn sample(&self, i: usize) -> Result<Cow<'_, Sample>, DataError>;
}

impl SampleSource for [Sample] {
    fn len(&self) -> usize {
        <[Sample]>::len(self)
    }

    fn sample(&self, i: usize) -> Result<Cow<'_, Sample>, DataError> {
        Ok(Cow::Borrowed(&self[i]))
    }
}

impl SampleSource for Vec<Sample> {
    fn len(&self) -> usize {
        self.as_slice().len()
    }

    fn sample(&self, i: usize) -> Result<Cow<'_, Sample>, DataError> {
        self.as_slice().sample(i)
    }
}

/// Some records of a mapped cache (one split, shuffled or capped), in this order.
#[derive(Debug)]
pub struct CacheView<'a> {
    cache: &'a MappedCache,
    records: Vec<usize>,
}

impl<'a> CacheView<'a> {
    /// The view of `records` (indices into `cache`) in the order given.
    pub fn new(cache: &'a MappedCache, records: Vec<usize>) -> Self {
        Self { cache, records }
    }

    pub fn records(&self) -> &[usize] {
        &self.records
    }
}

impl SampleSource for CacheView<'_> {
    fn len(&self) -> usize {
        self.records.len()
    }

    fn sample(&self, i: usize) -> Result<Cow<'_, Sample>, DataError> {
        self.cache.get(self.records[i]).map(Cow::Owned)
    }
}

/// The samples at `indices` of `source`, in that order: one batch.
pub fn fetch<S: SampleSource + ?Sized>(
    source: &S,
    indices: impl IntoIterator<Item = usize>,
) -> Result<Vec<Cow<'_, Sample>>, DataError> {
    indices.into_iter().map(|i| source.sample(i)).collect()
}
