//! DEFLATE (RFC 1951) compressor and zlib (RFC 1950) wrapper.
//!
//! LZ77 over a 32 KiB window: a hash of the next three bytes indexes chains of earlier
//! positions (`head` -> `prev` -> ...), searched up to `MAX_CHAIN` (256) deep for the
//! longest match (3..=258 bytes), with one step of lazy matching (a literal is emitted
//! when the next position matches longer). The token stream is cut into blocks of
//! `BLOCK_TOKENS` (32 768) tokens; each block is written with whichever of dynamic Huffman,
//! fixed Huffman or stored costs the fewest bits. Dynamic codes are Huffman codes
//! limited to 15 bits (7 for the code-length code) by halving the frequencies until the
//! tree is shallow enough; code lengths are run-length coded with symbols 16, 17, 18.
//!
//! **Invariant:** every Huffman code written is complete (Kraft sum exactly 1): an
//! alphabet with fewer than two used symbols gets dummy symbols, so strict inflaters
//! (zlib) accept every block.

/// Longest hash chain followed per position.
const MAX_CHAIN: usize = 256;
/// A match at least this long is taken without trying the next position.
const LAZY_LIMIT: usize = 128;
/// Tokens per block.
const BLOCK_TOKENS: usize = 1 << 15;
const WINDOW: usize = 1 << 15;
const HASH_BITS: u32 = 15;
const MIN_MATCH: usize = 3;
const MAX_MATCH: usize = 258;
const NONE: u32 = u32::MAX;

const LEN_BASE: [u16; 29] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131,
    163, 195, 227, 258,
];
const LEN_EXTRA: [u8; 29] = [
    0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0,
];
const DIST_BASE: [u16; 30] = [
    1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537,
    2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577,
];
const DIST_EXTRA: [u8; 30] = [
    0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13,
    13,
];
/// Order in which code-length code lengths are written.
const CL_ORDER: [usize; 19] = [
    16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15,
];

/// A literal byte or a back-reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Token {
    Literal(u8),
    Match { len: u16, dist: u16 },
}

/// zlib stream of `data`: header, DEFLATE blocks, Adler-32 of `data`.
pub fn zlib_compress(data: &[u8]) -> Vec<u8> {
    // CMF 0x78: DEFLATE, 32 KiB window; FLG 0x9c: default level, no dictionary,
    // (0x78 * 256 + 0x9c) % 31 == 0.
    let mut out = vec![0x78, 0x9c];
    out.extend_from_slice(&deflate(data));
    out.extend_from_slice(&adler32(data).to_be_bytes());
    out
}

/// Adler-32 checksum (RFC 1950).
pub fn adler32(data: &[u8]) -> u32 {
    const MOD: u32 = 65_521;
    let (mut a, mut b) = (1u32, 0u32);
    // 5552 is the largest run that cannot overflow `b` before reduction.
    for chunk in data.chunks(5552) {
        for &x in chunk {
            a += u32::from(x);
            b += a;
        }
        a %= MOD;
        b %= MOD;
    }
    (b << 16) | a
}

/// Raw DEFLATE stream of `data`.
pub fn deflate(data: &[u8]) -> Vec<u8> {
    let tokens = lz77(data);
    let mut w = BitWriter::default();
    if tokens.is_empty() {
        w.bits(1, 1);
        w.bits(1, 2);
        let (lit, _) = fixed_lengths();
        let codes = canonical_codes(&lit);
        w.bits(u32::from(codes[256]), u32::from(lit[256]));
        return w.finish();
    }
    let mut start = 0;
    let n_blocks = tokens.len().div_ceil(BLOCK_TOKENS);
    for (i, block) in tokens.chunks(BLOCK_TOKENS).enumerate() {
        let raw_len: usize = block
            .iter()
            .map(|t| match t {
                Token::Literal(_) => 1,
                Token::Match { len, .. } => usize::from(*len),
            })
            .sum();
        write_block(
            &mut w,
            block,
            &data[start..start + raw_len],
            i + 1 == n_blocks,
        );
        start += raw_len;
    }
    w.finish()
}

/// The LZ77 token stream of `data`.
fn lz77(data: &[u8]) -> Vec<Token> {
    let n = data.len();
    let mut head = vec![NONE; 1 << HASH_BITS];
    let mut prev = vec![NONE; WINDOW];
    let hash = |i: usize| -> usize {
        let v = u32::from(data[i]) | u32::from(data[i + 1]) << 8 | u32::from(data[i + 2]) << 16;
        (v.wrapping_mul(0x9E37_79B1) >> (32 - HASH_BITS)) as usize
    };
    let insert = |head: &mut [u32], prev: &mut [u32], i: usize| {
        if i + MIN_MATCH <= n {
            let h = hash(i);
            prev[i % WINDOW] = head[h];
            head[h] = i as u32;
        }
    };
    let find = |head: &[u32], prev: &[u32], i: usize| -> (usize, usize) {
        if i + MIN_MATCH > n {
            return (0, 0);
        }
        let max_len = MAX_MATCH.min(n - i);
        let (mut best_len, mut best_dist) = (0, 0);
        let mut cand = head[hash(i)];
        let mut chain = 0;
        while cand != NONE && chain < MAX_CHAIN {
            let c = cand as usize;
            if c >= i || i - c > WINDOW {
                break;
            }
            if data[c + best_len.min(max_len - 1)] == data[i + best_len.min(max_len - 1)] {
                let len = common_prefix(&data[c..c + max_len], &data[i..i + max_len]);
                if len > best_len {
                    best_len = len;
                    best_dist = i - c;
                    if len == max_len {
                        break;
                    }
                }
            }
            let next = prev[c % WINDOW];
            if next != NONE && next as usize >= c {
                break;
            }
            cand = next;
            chain += 1;
        }
        if best_len >= MIN_MATCH {
            (best_len, best_dist)
        } else {
            (0, 0)
        }
    };
    let mut tokens = Vec::with_capacity(n / 4 + 16);
    let mut i = 0;
    let mut pending: Option<(usize, usize)> = None;
    while i < n {
        let (len, dist) = pending.take().unwrap_or_else(|| find(&head, &prev, i));
        insert(&mut head, &mut prev, i);
        if len >= MIN_MATCH {
            if len < LAZY_LIMIT && i + 1 < n {
                let next = find(&head, &prev, i + 1);
                if next.0 > len {
                    tokens.push(Token::Literal(data[i]));
                    i += 1;
                    pending = Some(next);
                    continue;
                }
            }
            tokens.push(Token::Match {
                len: len as u16,
                dist: dist as u16,
            });
            for j in i + 1..i + len {
                insert(&mut head, &mut prev, j);
            }
            i += len;
        } else {
            tokens.push(Token::Literal(data[i]));
            i += 1;
        }
    }
    tokens
}

/// Length of the common prefix of two slices, compared eight bytes at a time.
fn common_prefix(a: &[u8], b: &[u8]) -> usize {
    let n = a.len().min(b.len());
    let mut i = 0;
    for (ca, cb) in a[..n].chunks_exact(8).zip(b[..n].chunks_exact(8)) {
        let x = u64::from_le_bytes(ca.try_into().unwrap_or([0; 8]))
            ^ u64::from_le_bytes(cb.try_into().unwrap_or([0; 8]));
        if x != 0 {
            return i + (x.trailing_zeros() / 8) as usize;
        }
        i += 8;
    }
    i + a[i..n]
        .iter()
        .zip(&b[i..n])
        .take_while(|(x, y)| x == y)
        .count()
}

fn length_code(len: u16) -> (usize, u32, u32) {
    let i = LEN_BASE.partition_point(|&b| b <= len) - 1;
    (
        257 + i,
        u32::from(len - LEN_BASE[i]),
        u32::from(LEN_EXTRA[i]),
    )
}

fn dist_code(dist: u16) -> (usize, u32, u32) {
    let i = DIST_BASE.partition_point(|&b| b <= dist) - 1;
    (i, u32::from(dist - DIST_BASE[i]), u32::from(DIST_EXTRA[i]))
}

fn fixed_lengths() -> ([u8; 288], [u8; 30]) {
    let mut lit = [0u8; 288];
    for (i, l) in lit.iter_mut().enumerate() {
        *l = match i {
            0..=143 => 8,
            144..=255 => 9,
            256..=279 => 7,
            _ => 8,
        };
    }
    (lit, [5u8; 30])
}

/// Huffman code lengths for `freqs`, none longer than `limit`. Every symbol with a
/// non-zero frequency gets a code; at least two symbols must be used.
fn huffman_lengths(freqs: &[u32], limit: u8) -> Vec<u8> {
    let mut f: Vec<u64> = freqs.iter().map(|&x| u64::from(x)).collect();
    loop {
        let lens = tree_depths(&f);
        if lens.iter().all(|&l| l <= limit) {
            return lens;
        }
        for x in f.iter_mut().filter(|x| **x > 0) {
            *x = x.div_ceil(2);
        }
    }
}

/// Leaf depths of a Huffman tree over the non-zero frequencies.
fn tree_depths(f: &[u64]) -> Vec<u8> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut lens = vec![0u8; f.len()];
    let leaves: Vec<usize> = (0..f.len()).filter(|&i| f[i] > 0).collect();
    if leaves.len() == 1 {
        lens[leaves[0]] = 1;
        return lens;
    }
    // Nodes 0..leaves.len() are leaves, later ones internal; parent[node] links upward.
    let mut parent: Vec<usize> = vec![usize::MAX; leaves.len()];
    let mut heap: BinaryHeap<Reverse<(u64, usize)>> = leaves
        .iter()
        .enumerate()
        .map(|(node, &sym)| Reverse((f[sym], node)))
        .collect();
    while heap.len() > 1 {
        let (Some(Reverse((wa, a))), Some(Reverse((wb, b)))) = (heap.pop(), heap.pop()) else {
            break;
        };
        let node = parent.len();
        parent.push(usize::MAX);
        parent[a] = node;
        parent[b] = node;
        heap.push(Reverse((wa + wb, node)));
    }
    for (leaf, &sym) in leaves.iter().enumerate() {
        let (mut d, mut node) = (0u8, leaf);
        while parent[node] != usize::MAX {
            node = parent[node];
            d = d.saturating_add(1);
        }
        lens[sym] = d;
    }
    lens
}

/// Canonical codes for `lens`, bit-reversed for LSB-first output.
fn canonical_codes(lens: &[u8]) -> Vec<u16> {
    let mut count = [0u16; 16];
    for &l in lens {
        count[usize::from(l)] += 1;
    }
    count[0] = 0;
    let mut next = [0u16; 16];
    let mut code = 0u16;
    for bits in 1..16 {
        code = (code + count[bits - 1]) << 1;
        next[bits] = code;
    }
    lens.iter()
        .map(|&l| {
            if l == 0 {
                return 0;
            }
            let c = next[usize::from(l)];
            next[usize::from(l)] += 1;
            c.reverse_bits() >> (16 - u32::from(l))
        })
        .collect()
}

/// Makes sure at least two symbols are used, so the code built is complete.
fn with_two_symbols(mut freqs: Vec<u32>) -> Vec<u32> {
    let mut used = freqs.iter().filter(|&&f| f > 0).count();
    for f in freqs.iter_mut() {
        if used >= 2 {
            break;
        }
        if *f == 0 {
            *f = 1;
            used += 1;
        }
    }
    freqs
}

/// Run-length codes the code lengths: `(symbol, extra value, extra bits)`.
fn rle_lengths(seq: &[u8]) -> Vec<(u8, u32, u32)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < seq.len() {
        let l = seq[i];
        let run = seq[i..].iter().take_while(|&&x| x == l).count();
        let mut r = run;
        if l == 0 {
            while r >= 11 {
                let k = r.min(138);
                out.push((18, (k - 11) as u32, 7));
                r -= k;
            }
            if r >= 3 {
                out.push((17, (r - 3) as u32, 3));
                r = 0;
            }
        } else {
            out.push((l, 0, 0));
            r -= 1;
            while r >= 3 {
                let k = r.min(6);
                out.push((16, (k - 3) as u32, 2));
                r -= k;
            }
        }
        out.extend(std::iter::repeat_n((l, 0, 0), r));
        i += run;
    }
    out
}

fn write_block(w: &mut BitWriter, tokens: &[Token], raw: &[u8], last: bool) {
    let mut lit_freq = vec![0u32; 286];
    let mut dist_freq = vec![0u32; 30];
    for t in tokens {
        match *t {
            Token::Literal(b) => lit_freq[usize::from(b)] += 1,
            Token::Match { len, dist } => {
                lit_freq[length_code(len).0] += 1;
                dist_freq[dist_code(dist).0] += 1;
            }
        }
    }
    lit_freq[256] = 1;
    let lit_lens = huffman_lengths(&with_two_symbols(lit_freq.clone()), 15);
    let dist_lens = huffman_lengths(&with_two_symbols(dist_freq.clone()), 15);
    let hlit = 257.max(lit_lens.iter().rposition(|&l| l > 0).map_or(0, |p| p + 1));
    let hdist = 1.max(dist_lens.iter().rposition(|&l| l > 0).map_or(0, |p| p + 1));
    let mut seq = lit_lens[..hlit].to_vec();
    seq.extend_from_slice(&dist_lens[..hdist]);
    let rle = rle_lengths(&seq);
    let mut cl_freq = vec![0u32; 19];
    for &(sym, _, _) in &rle {
        cl_freq[usize::from(sym)] += 1;
    }
    let cl_lens = huffman_lengths(&with_two_symbols(cl_freq), 7);
    let hclen = 4.max(
        CL_ORDER
            .iter()
            .rposition(|&s| cl_lens[s] > 0)
            .map_or(0, |p| p + 1),
    );

    let data_bits = |lit: &[u8], dist: &[u8]| -> u64 {
        let mut bits = 0;
        for s in 0..286 {
            let extra = if s > 256 {
                u64::from(LEN_EXTRA[s - 257])
            } else {
                0
            };
            bits += u64::from(lit_freq[s]) * (u64::from(lit[s]) + extra);
        }
        for s in 0..30 {
            bits += u64::from(dist_freq[s]) * (u64::from(dist[s]) + u64::from(DIST_EXTRA[s]));
        }
        bits
    };
    let header_bits = 14
        + 3 * hclen as u64
        + rle
            .iter()
            .map(|&(s, _, e)| u64::from(cl_lens[usize::from(s)]) + u64::from(e))
            .sum::<u64>();
    let dynamic = 3 + header_bits + data_bits(&lit_lens, &dist_lens);
    let (fixed_lit, fixed_dist) = fixed_lengths();
    let fixed = 3 + data_bits(&fixed_lit, &fixed_dist);
    let chunks = raw.len().div_ceil(65_535).max(1) as u64;
    let stored = chunks * (3 + 7 + 32) + 8 * raw.len() as u64;

    if stored < dynamic.min(fixed) {
        let n = raw.chunks(65_535).count().max(1);
        for (i, chunk) in raw.chunks(65_535).enumerate() {
            w.bits(u32::from(last && i + 1 == n), 1);
            w.bits(0, 2);
            w.align();
            let len = chunk.len() as u16;
            w.bytes(&len.to_le_bytes());
            w.bytes(&(!len).to_le_bytes());
            w.bytes(chunk);
        }
        return;
    }
    w.bits(u32::from(last), 1);
    if fixed <= dynamic {
        w.bits(1, 2);
        write_tokens(w, tokens, &fixed_lit, &fixed_dist);
    } else {
        w.bits(2, 2);
        w.bits((hlit - 257) as u32, 5);
        w.bits((hdist - 1) as u32, 5);
        w.bits((hclen - 4) as u32, 4);
        for &s in &CL_ORDER[..hclen] {
            w.bits(u32::from(cl_lens[s]), 3);
        }
        let cl_codes = canonical_codes(&cl_lens);
        for &(s, extra, n) in &rle {
            let s = usize::from(s);
            w.bits(u32::from(cl_codes[s]), u32::from(cl_lens[s]));
            w.bits(extra, n);
        }
        write_tokens(w, tokens, &lit_lens, &dist_lens);
    }
}

fn write_tokens(w: &mut BitWriter, tokens: &[Token], lit_lens: &[u8], dist_lens: &[u8]) {
    let lit_codes = canonical_codes(lit_lens);
    let dist_codes = canonical_codes(dist_lens);
    for t in tokens {
        match *t {
            Token::Literal(b) => {
                let s = usize::from(b);
                w.bits(u32::from(lit_codes[s]), u32::from(lit_lens[s]));
            }
            Token::Match { len, dist } => {
                let (s, extra, n) = length_code(len);
                w.bits(u32::from(lit_codes[s]), u32::from(lit_lens[s]));
                w.bits(extra, n);
                let (s, extra, n) = dist_code(dist);
                w.bits(u32::from(dist_codes[s]), u32::from(dist_lens[s]));
                w.bits(extra, n);
            }
        }
    }
    w.bits(u32::from(lit_codes[256]), u32::from(lit_lens[256]));
}

/// LSB-first bit packer.
#[derive(Default)]
struct BitWriter {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl BitWriter {
    fn bits(&mut self, value: u32, count: u32) {
        self.acc |= u64::from(value) << self.n;
        self.n += count;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    fn align(&mut self) {
        if self.n > 0 {
            self.out.push(self.acc as u8);
            self.acc = 0;
            self.n = 0;
        }
    }

    fn bytes(&mut self, b: &[u8]) {
        debug_assert_eq!(self.n, 0);
        self.out.extend_from_slice(b);
    }

    fn finish(mut self) -> Vec<u8> {
        self.align();
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Kraft sum of a code, in units of 2^-15.
    fn kraft(lens: &[u8]) -> u32 {
        lens.iter()
            .filter(|&&l| l > 0)
            .map(|&l| 1u32 << (15 - l))
            .sum()
    }

    #[test]
    fn adler_known_value() {
        assert_eq!(adler32(b"Wikipedia"), 0x11E6_0398);
        assert_eq!(adler32(b""), 1);
    }

    #[test]
    fn codes_are_complete_and_limited() {
        // Fibonacci frequencies force a deep tree, which must be cut to the limit.
        let mut f = vec![0u32; 40];
        let (mut a, mut b) = (1u32, 1u32);
        for x in f.iter_mut().take(30) {
            *x = a;
            (a, b) = (b, a.saturating_add(b));
        }
        let lens = huffman_lengths(&f, 15);
        assert!(lens.iter().all(|&l| l <= 15));
        assert_eq!(kraft(&lens), 1 << 15);
        assert!(lens[..30].iter().all(|&l| l > 0) && lens[30..].iter().all(|&l| l == 0));
        let lens = huffman_lengths(&with_two_symbols(vec![0, 0, 5, 0]), 7);
        assert_eq!(kraft(&lens), 1 << 15);
        let lens = huffman_lengths(&with_two_symbols(vec![0; 30]), 15);
        assert_eq!(kraft(&lens), 1 << 15);
    }

    #[test]
    fn canonical_codes_match_rfc_example() {
        // RFC 1951 section 3.2.2: lengths (3, 3, 3, 3, 3, 2, 4, 4) give
        // 010 011 100 101 110 00 1110 1111.
        let codes = canonical_codes(&[3, 3, 3, 3, 3, 2, 4, 4]);
        let want = [0b010u16, 0b011, 0b100, 0b101, 0b110, 0b00, 0b1110, 0b1111];
        let lens = [3u32, 3, 3, 3, 3, 2, 4, 4];
        for i in 0..8 {
            assert_eq!(codes[i], want[i].reverse_bits() >> (16 - lens[i]));
        }
    }

    #[test]
    fn lz77_round_trips_through_its_own_tokens() {
        let mut data = Vec::new();
        for i in 0..20_000u32 {
            data.push((i % 7) as u8);
            if i % 1000 == 0 {
                data.extend_from_slice(b"portpilot");
            }
        }
        let tokens = lz77(&data);
        let mut out: Vec<u8> = Vec::new();
        for t in &tokens {
            match *t {
                Token::Literal(b) => out.push(b),
                Token::Match { len, dist } => {
                    for _ in 0..len {
                        out.push(out[out.len() - usize::from(dist)]);
                    }
                }
            }
        }
        assert_eq!(out, data);
        assert!(tokens.len() < data.len() / 50);
    }

    #[test]
    fn length_and_distance_codes() {
        assert_eq!(length_code(3), (257, 0, 0));
        assert_eq!(length_code(12), (265, 1, 1));
        assert_eq!(length_code(258), (285, 0, 0));
        assert_eq!(length_code(257), (284, 30, 5));
        assert_eq!(dist_code(1), (0, 0, 0));
        assert_eq!(dist_code(32_768), (29, 8191, 13));
    }
}
