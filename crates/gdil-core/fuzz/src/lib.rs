//! Shared byte decoder for the fuzz targets: turns the libFuzzer input into
//! small integers and floats that mix ordinary values with NaN, ±inf,
//! ±1e±300, subnormals and exact repeats.

/// Sequential reader over the fuzz input; returns zeros once exhausted.
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
    last: f64,
}

const SPECIAL: [f64; 12] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e300,
    -1e300,
    1e-300,
    f64::MIN_POSITIVE / 4.0,
    f64::EPSILON,
];

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Bytes {
            data,
            pos: 0,
            last: 0.0,
        }
    }

    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }

    pub fn u16(&mut self) -> u16 {
        u16::from(self.u8()) | (u16::from(self.u8()) << 8)
    }

    /// Integer in `0..=max`.
    pub fn upto(&mut self, max: usize) -> usize {
        if max == 0 {
            return 0;
        }
        usize::from(self.u16()) % (max + 1)
    }

    pub fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }

    /// A float: mostly moderate, sometimes special, repeated or raw bits.
    pub fn f64(&mut self) -> f64 {
        let tag = self.u8();
        let v = match tag {
            0..=179 => f64::from(self.u16() as i16) / 1000.0,
            180..=209 => SPECIAL[usize::from(tag - 180) % SPECIAL.len()],
            210..=229 => self.last,
            230..=239 => f64::from(self.u16() as i16) * 1e6,
            _ => {
                let mut b = [0u8; 8];
                for x in &mut b {
                    *x = self.u8();
                }
                f64::from_le_bytes(b)
            }
        };
        self.last = v;
        v
    }

    /// A finite, moderate float (for sizes/steps that would otherwise only
    /// exercise the up-front validation).
    pub fn moderate(&mut self) -> f64 {
        f64::from(self.u16() as i16) / 1000.0
    }

    pub fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.f64()).collect()
    }
}

/// All values finite?
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}
