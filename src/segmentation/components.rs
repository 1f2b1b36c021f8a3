//! 8-connected component labelling (two-pass union–find).

use super::mask::Mask;

/// One 8-connected component of a mask.
#[derive(Clone, Debug, PartialEq)]
pub struct Component {
    /// Its label in [`Labeling::labels`] (1-based, numbered in raster order of first pixel).
    pub label: u32,
    /// Number of pixels.
    pub area: usize,
    /// Mean of its pixel centres (x, y).
    pub centroid: (f64, f64),
    /// Bounding box `(x0, y0, x1, y1)`, inclusive.
    pub bbox: (usize, usize, usize, usize),
    /// Row-major index of its first pixel in raster order (the top-left-most pixel: smallest
    /// y, then smallest x).
    pub first_pixel: usize,
}

/// A labelled mask.
#[derive(Clone, Debug, PartialEq)]
pub struct Labeling {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Per pixel: 0 for background, else the component's label.
    pub labels: Vec<u32>,
    /// The components, sorted by area descending, ties by first pixel.
    pub components: Vec<Component>,
}

impl Labeling {
    /// The mask of the pixels with `label` (empty for an unknown label).
    pub fn mask_of(&self, label: u32) -> Mask {
        let data = self.labels.iter().map(|&l| l == label && label != 0).collect();
        Mask { width: self.width, height: self.height, data }
    }
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        // Path halving keeps the trees shallow.
        parent[a as usize] = parent[parent[a as usize] as usize];
        a = parent[a as usize];
    }
    a
}

fn union(parent: &mut [u32], a: u32, b: u32) -> u32 {
    let (ra, rb) = (find(parent, a), find(parent, b));
    let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
    parent[hi as usize] = lo;
    lo
}

/// Labels the 8-connected components of `mask`.
pub fn label_components(mask: &Mask) -> Labeling {
    let (w, h) = (mask.width, mask.height);
    let mut labels = vec![0u32; mask.data.len()];
    // parent[0] is the background; provisional labels start at 1.
    let mut parent: Vec<u32> = vec![0];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !mask.data[i] {
                continue;
            }
            // Already visited 8-neighbours: W, NW, N, NE.
            let mut current = 0u32;
            let mut visit = |l: u32, parent: &mut Vec<u32>| {
                if l != 0 {
                    current = if current == 0 { find(parent, l) } else { union(parent, current, l) };
                }
            };
            if x > 0 {
                visit(labels[i - 1], &mut parent);
            }
            if y > 0 {
                let up = i - w;
                if x > 0 {
                    visit(labels[up - 1], &mut parent);
                }
                visit(labels[up], &mut parent);
                if x + 1 < w {
                    visit(labels[up + 1], &mut parent);
                }
            }
            if current == 0 {
                current = parent.len() as u32;
                parent.push(current);
            }
            labels[i] = current;
        }
    }

    // Second pass: final labels in raster order of first appearance, with statistics.
    let mut final_of = vec![0u32; parent.len()];
    // Running sums in `centroid` until the end.
    let mut components: Vec<Component> = Vec::new();
    for (i, label) in labels.iter_mut().enumerate() {
        if *label == 0 {
            continue;
        }
        let root = find(&mut parent, *label) as usize;
        if final_of[root] == 0 {
            components.push(Component {
                label: components.len() as u32 + 1,
                area: 0,
                centroid: (0.0, 0.0),
                bbox: (usize::MAX, usize::MAX, 0, 0),
                first_pixel: i,
            });
            final_of[root] = components.len() as u32;
        }
        *label = final_of[root];
        let (x, y) = (i % w, i / w);
        let c = &mut components[*label as usize - 1];
        c.area += 1;
        c.centroid = (c.centroid.0 + x as f64, c.centroid.1 + y as f64);
        c.bbox = (c.bbox.0.min(x), c.bbox.1.min(y), c.bbox.2.max(x), c.bbox.3.max(y));
    }
    for c in &mut components {
        c.centroid = (c.centroid.0 / c.area as f64, c.centroid.1 / c.area as f64);
    }
    components.sort_by(|a, b| b.area.cmp(&a.area).then(a.first_pixel.cmp(&b.first_pixel)));
    Labeling { width: w, height: h, labels, components }
}

/// The 8-connected components of `mask`, sorted by area descending (ties by first pixel).
pub fn components(mask: &Mask) -> Vec<Component> {
    label_components(mask).components
}

/// The mask of the largest 8-connected component (ties: the one whose first pixel comes first
/// in raster order); `None` when `mask` is empty.
pub fn largest_component(mask: &Mask) -> Option<Mask> {
    let l = label_components(mask);
    l.components.first().map(|c| l.mask_of(c.label))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_ascii(rows: &[&str]) -> Mask {
        let w = rows[0].len();
        Mask::from_fn(w, rows.len(), |x, y| rows[y].as_bytes()[x] == b'#')
    }

    #[test]
    fn three_blobs() {
        let m = from_ascii(&[
            "##......#.",
            "##.....##.",
            ".......#..",
            "...#.....#",
            "..###....#",
            "...#......",
            "#........#",
        ]);
        let c = components(&m);
        // Blob A: 4 px square; blob B: diagonal chain (8-connected), 4 px; blob C: plus, 5 px;
        // blob D: 2 px vertical pair; singles at (0, 6) and (9, 6).
        let areas: Vec<usize> = c.iter().map(|c| c.area).collect();
        assert_eq!(areas, vec![5, 4, 4, 2, 1, 1]);
        assert_eq!(c[0].bbox, (2, 3, 4, 5));
        assert_eq!(c[0].centroid, (3.0, 4.0));
        // Equal areas: the square (first pixel 0) precedes the chain (first pixel 8).
        assert_eq!((c[1].first_pixel, c[2].first_pixel), (0, 8));
        assert_eq!(c[1].centroid, (0.5, 0.5));
        assert_eq!(c[2].bbox, (7, 0, 8, 2));
        assert_eq!((c[4].first_pixel, c[5].first_pixel), (60, 69));
    }

    #[test]
    fn hand_made_image_with_three_blobs() {
        // A 12×8 image: an L (7 px), a 3×3 square (9 px) and a U (7 px) that union–find must
        // merge across its two arms.
        let m = from_ascii(&[
            "#...........",
            "#.....#.#...",
            "#.....#.#...",
            "####..###...",
            "............",
            ".........###",
            ".........###",
            ".........###",
        ]);
        let l = label_components(&m);
        assert_eq!(l.components.len(), 3);
        let areas: Vec<usize> = l.components.iter().map(|c| c.area).collect();
        assert_eq!(areas, vec![9, 7, 7]);
        assert_eq!(l.components[0].bbox, (9, 5, 11, 7));
        assert_eq!(l.components[1].bbox, (0, 0, 3, 3));
        assert_eq!(l.components[2].bbox, (6, 1, 8, 3));
        // Every set pixel carries a label, background carries 0.
        assert!(m.data.iter().zip(&l.labels).all(|(&b, &lab)| b == (lab != 0)));
        let largest = largest_component(&m).unwrap();
        assert_eq!(largest.area(), 9);
        assert!(largest.get(10, 6) && !largest.get(0, 0));
    }

    #[test]
    fn empty_and_full() {
        assert!(components(&Mask::empty(4, 3)).is_empty());
        assert!(largest_component(&Mask::empty(4, 3)).is_none());
        assert!(components(&Mask::empty(0, 0)).is_empty());
        let full = components(&Mask::from_fn(6, 5, |_, _| true));
        assert_eq!(full.len(), 1);
        assert_eq!(full[0].area, 30);
    }

    #[test]
    fn w_shape_needs_union() {
        // Arms that only meet at the bottom, joined via NE neighbours.
        let m = from_ascii(&["#...#...#", ".#.#.#.#.", "..#...#.."]);
        assert_eq!(components(&m).len(), 1);
    }
}
