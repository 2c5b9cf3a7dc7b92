function seed_crash(scenario, trajectory)
% The seed tutorial's loop in GNU Octave (or MATLAB), as crashval's external engine `octave`:
%   octave-cli --eval "seed_crash('SCENARIO.json', 'TRAJECTORY.csv')"
% Written from the tutorial's description: 15 lumped masses, springs and dampers between
% neighbours, a penalty wall on the front mass, semi-implicit Euler. It reads the resolved
% scenario crashval writes (engines/external.py) and writes the trajectory it reads back.
% What the seed's loop has no term for (crush curves, an occupant) it refuses with exit 69,
% and the reason as its first line on stderr, which crashval reports as an unsupported run.
s = jsondecode(fileread(scenario));
if ~isempty(s.occupant)
  fprintf(2, 'the seed''s loop has no occupant\n');
  exit(69);
end
% jsondecode reads a list of nulls as NaNs, of laws as a struct array, of both as a cell array
if iscell(s.crush)
  plastic = any(~cellfun(@isempty, s.crush));
else
  plastic = isstruct(s.crush) || ~all(isnan(s.crush(:)));
end
if plastic
  fprintf(2, 'the seed''s loop has linear springs only (no crush curves)\n');
  exit(69);
end

n = s.n_masses;
m = s.masses_kg(:);
k = s.stiffness_N_per_m(:);          % spring i joins masses i and i+1 (n-1 of them)
c = s.damping_N_s_per_m(:);
rest = s.rest_lengths_m(:);
kw = s.wall_stiffness_N_per_m;
cw = s.wall_damping_N_s_per_m;
dt = s.step_s;
N = s.n_steps;
x = s.initial_positions_m(:);
v = s.initial_velocities_m_per_s(:);

wl = s.wall_law;                    % the wall's contact law (code 0: k_w, c_w above)
su = s.stackup;                      % the stack-up contact between neighbours
lmin = su.min_lengths_m(:);
% per-impact restitution (engines/external.py's "impacts"): each contact's chi is set at its
% onset from its own closing speed and cleared when it opens; NaN while open
chiw = NaN;
chis = NaN(max(n - 1, 0), 1);

X = zeros(N + 1, n); V = zeros(N + 1, n); A = zeros(N + 1, n); W = zeros(N + 1, 1);
for j = 1:N + 1
  % spring and damper forces between neighbours: +f on the front one, -f on the rear one
  f = k .* (x(2:n) - x(1:n-1) - rest) + c .* (v(2:n) - v(1:n-1));
  F = [f; 0] - [0; f];
  % stack-up: a segment shorter than its minimum pushes its two masses apart
  if n > 1
    p = lmin - (x(2:n) - x(1:n-1));
    r = v(1:n-1) - v(2:n);
    chis = commit(su, chis, p, r);
    if any(p > 0)
      fs = law_force(su, max(p, 0), r, chis) .* (p > 0);
      F = F - [fs; 0] + [0; fs];
    end
  end
  % contact: the wall at x = 0 pushes the front mass while it penetrates
  wall = 0;
  if ~s.wall_bonded
    chiw = commit(wl, chiw, -x(1), -v(1));
  end
  if s.wall_bonded || x(1) < 0
    if wl.code == 0 || s.wall_bonded
      wall = -kw * x(1) - cw * v(1);
      if ~s.wall_bonded && wall < 0
        wall = 0;
      end
    else
      wall = law_force(wl, -x(1), -v(1), chiw);
    end
  end
  F(1) = F(1) + wall;
  a = F ./ m;
  X(j, :) = x'; V(j, :) = v'; A(j, :) = a'; W(j) = wall;
  % semi-implicit Euler: the new velocity moves the position
  v = v + a * dt;
  x = x + v * dt;
end

fid = fopen(trajectory, 'w');
header = [{'t_s'}, arrayfun(@(i) sprintf('x_%d_m', i), 0:n-1, 'UniformOutput', false), ...
          arrayfun(@(i) sprintf('v_%d_m_per_s', i), 0:n-1, 'UniformOutput', false), {'wall_force_N'}, ...
          arrayfun(@(i) sprintf('a_%d_m_per_s2', i), 0:n-1, 'UniformOutput', false)];
fprintf(fid, '%s\n', strjoin(header, ','));
row = [repmat('%.17g,', 1, 3 * n + 1) '%.17g\n'];
fprintf(fid, row, [(0:N)' * dt, X, V, W, A]');
fclose(fid);
end

function f = law_force(L, p, r, chi)
% A contact law at penetration p > 0 closing at rate r, chi its impact's (engines/external.py's "forces").
f = L.stiffness_N_per_m_to_the_n * p .^ L.exponent;
if L.code == 0
  f = f + L.damping_N_s_per_m * r;
elseif L.code >= 2
  f = f .* (1 + chi .* r);
end
f = max(f, 0);
end

function chi = commit(L, chi, p, r)
% Once a step, from its start: a contact in contact (or touching and closing) with no impact
% under way takes chi = factor / max(r, resting speed); an open one is cleared.
if L.code < 2
  return;
end
inside = p > 0 | (r > 0 & p > -r * L.touch_s);
start = inside & isnan(chi);
chi(start) = L.factor ./ max(r(start), L.resting_speed_m_per_s);
chi(~inside) = NaN;
end
