//! A fixed row of bits, 64 to a word: which slots hold points, which pixels were
//! probed, which tiles must be drawn again.
use serde::de::Error;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `len` bits, all clear at first.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Bits {
    words: Vec<u64>,
    len: usize,
}

impl Bits {
    /// `len` bits, all clear.
    pub fn new(len: usize) -> Bits {
        Bits { words: vec![0; len.div_ceil(64)], len }
    }

    /// The bits of `words`, `len` of them; `None` when the words do not hold
    /// exactly that many (a set bit past `len` included).
    pub fn from_words(words: Vec<u64>, len: usize) -> Option<Bits> {
        let tail_clear = len.is_multiple_of(64) || words.last().is_none_or(|&w| w >> (len % 64) == 0);
        (words.len() == len.div_ceil(64) && tail_clear).then_some(Bits { words, len })
    }

    /// The bits as words, bit `i` at bit `i % 64` of word `i / 64`; the bits of the
    /// last word past [`Bits::len`] are clear.
    pub fn words(&self) -> &[u64] {
        &self.words
    }

    /// How many bits there are, set or clear.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no bits at all (not whether none is set: [`Bits::count`]).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether bit `i` is set. `i` must be below [`Bits::len`] (the last word's
    /// spare bits are not checked).
    #[inline]
    pub fn get(&self, i: usize) -> bool {
        self.words[i / 64] >> (i % 64) & 1 == 1
    }

    /// Sets bit `i`, below [`Bits::len`].
    #[inline]
    pub fn set(&mut self, i: usize) {
        self.words[i / 64] |= 1 << (i % 64);
    }

    /// Clears bit `i`.
    #[inline]
    pub fn clear(&mut self, i: usize) {
        self.words[i / 64] &= !(1 << (i % 64));
    }

    /// Sets bit `i`; whether it was clear.
    #[inline]
    pub fn insert(&mut self, i: usize) -> bool {
        let (w, b) = (i / 64, 1u64 << (i % 64));
        let was = self.words[w] & b == 0;
        self.words[w] |= b;
        was
    }

    /// Clears every bit.
    pub fn clear_all(&mut self) {
        self.words.fill(0);
    }

    /// Sets every bit, and only those below [`Bits::len`].
    pub fn set_all(&mut self) {
        self.words.fill(u64::MAX);
        if !self.len.is_multiple_of(64)
            && let Some(last) = self.words.last_mut()
        {
            *last = (1 << (self.len % 64)) - 1;
        }
    }

    /// How many bits are set.
    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// How many bits of `range` are set.
    pub fn count_in(&self, range: std::ops::Range<usize>) -> usize {
        self.ones_in(range).count()
    }

    /// Whether any bit of `range` is set.
    pub fn any_in(&self, range: std::ops::Range<usize>) -> bool {
        self.ones_in(range).next().is_some()
    }

    /// The set bits, in order.
    pub fn ones(&self) -> impl Iterator<Item = usize> + '_ {
        self.ones_in(0..self.len)
    }

    /// The set bits of `range`, in order.
    pub fn ones_in(&self, range: std::ops::Range<usize>) -> impl Iterator<Item = usize> + '_ {
        let (start, end) = (range.start.min(self.len), range.end.min(self.len));
        let words = start / 64..end.div_ceil(64);
        words.flat_map(move |w| {
            let mut word = self.words[w];
            if w == start / 64 {
                word &= u64::MAX << (start % 64);
            }
            if w == end / 64 && !end.is_multiple_of(64) {
                word &= (1 << (end % 64)) - 1;
            }
            std::iter::from_fn(move || {
                (word != 0).then(|| {
                    let b = word.trailing_zeros() as usize;
                    word &= word - 1;
                    w * 64 + b
                })
            })
        })
    }

    /// The bytes it takes.
    pub fn bytes(&self) -> u64 {
        self.words.len() as u64 * 8
    }
}

/// Written as the length and the words' bytes; read back only if they agree.
impl Serialize for Bits {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (self.len as u64, serde_bytes(&self.words)).serialize(s)
    }
}

impl<'de> Deserialize<'de> for Bits {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let (len, bytes): (u64, Bytes) = Deserialize::deserialize(d)?;
        if !bytes.0.len().is_multiple_of(8) {
            return Err(D::Error::custom("bits that are not whole words"));
        }
        let words = bytemuck::pod_collect_to_vec(&bytes.0);
        let len = usize::try_from(len).map_err(D::Error::custom)?;
        Bits::from_words(words, len).ok_or_else(|| D::Error::custom("bits whose words and length disagree"))
    }
}

/// The words as one byte string.
fn serde_bytes(words: &[u64]) -> impl Serialize + '_ {
    struct Words<'a>(&'a [u64]);
    impl Serialize for Words<'_> {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_bytes(bytemuck::cast_slice(self.0))
        }
    }
    Words(words)
}

/// A byte string, read.
struct Bytes(Vec<u8>);

impl<'de> Deserialize<'de> for Bytes {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl serde::de::Visitor<'_> for Visit {
            type Value = Bytes;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "bytes")
            }
            fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Bytes, E> {
                Ok(Bytes(v.to_vec()))
            }
        }
        d.deserialize_bytes(Visit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_count_and_list_what_was_set() {
        let mut b = Bits::new(200);
        for i in [0, 5, 63, 64, 130, 199] {
            assert!(b.insert(i));
        }
        assert!(!b.insert(5));
        assert_eq!(b.count(), 6);
        assert_eq!(b.ones().collect::<Vec<_>>(), vec![0, 5, 63, 64, 130, 199]);
        assert_eq!(b.ones_in(6..131).collect::<Vec<_>>(), vec![63, 64, 130]);
        assert_eq!(b.count_in(64..130), 1);
        assert!(!b.any_in(65..130));
        b.set_all();
        assert_eq!(b.count(), 200);
        assert!(Bits::from_words(b.words().to_vec(), 200).is_some());
        assert!(Bits::from_words(b.words().to_vec(), 199).is_none(), "a bit past the end");
        assert!(Bits::from_words(vec![0; 3], 200).is_none());
    }
}
