# mean and s.e. of f_muavg (column 4) over the 2000-step windows of each run block of shear.log
/^Step/ { blk++; first = 1; next }
/^Loop time/ { blk_end = 1 }
blk && $1 ~ /^[0-9]+$/ && NF == 5 {
  if (first) { first = 0; next }            # the run's first line (no window yet)
  if ($1 % 2000 != 0 || $4 == 0) next       # the run's last line / incomplete window
  n[blk]++; s[blk] += $4; ss[blk] += $4 * $4
}
END { for (b = 1; b <= blk; b++) if (n[b]) { m = s[b] / n[b]; sd = sqrt(ss[b] / n[b] - m * m);
  printf "run %d: %d windows of 2000 steps, mean mu %.4f, sd %.4f, s.e. (uncorrelated) %.4f\n", b, n[b], m, sd, sd / sqrt(n[b]) } }
