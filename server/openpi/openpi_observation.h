// OpenpiObservationSpec: which keys an openpi client sends for a bundle, and how one decoded
// openpi observation (the msgpack map openpi-client's WebsocketClientPolicy sends, arrays in
// its msgpack_numpy encoding: openpi_wire.h) becomes a seam::v1::Observation; and a batched
// frame ({"batch": [obs_0, ...]}) becomes one per row.
//
// Contract
// - Profiles name openpi's client layouts (openpi's libero/droid/aloha input transforms):
//     generic  "observation/<camera>" per bundle camera (each optional), "observation/state"
//              [state_dim], "prompt".
//     libero   "observation/image" -> cameras[0], "observation/wrist_image" -> cameras[1],
//              "observation/state" [8], "prompt".
//     droid    "observation/exterior_image_1_left" -> cameras[0], "observation/wrist_image_left"
//              -> cameras[1], "observation/joint_position" [7] then "observation/gripper_position"
//              [1] concatenated into state [8], "prompt".
//     aloha    map "images" with "cam_high", "cam_left_wrist", "cam_right_wrist" -> cameras[0..2]
//              ("cam_low" accepted and ignored: the bundle has no slot for it), "state" [14],
//              "prompt".
//   Bundle cameras a profile does not fill are left out of the Observation (the server masks
//   them). Create refuses a profile whose state size differs from state_dim or that needs
//   more cameras than the bundle has.
// - Decode, images: an ndarray of dtype uint8 ("|u1") or float ("<f4", "<f8", values in
//   [0, 1], scaled by 255, rounded and clamped; non-finite refused), shaped [H, W, 3] or
//   [3, H, W] (taken as CHW when dim 0 is 3 and dim 2 is not, and transposed), H, W >= 1, any
//   size. Output: CameraImage{camera, pixels uint8 [H, W, 3]}, in bundle camera order.
// - Decode, state: an ndarray of a float, int or uint dtype, or a msgpack array of numbers,
//   of exactly the key's length (a key of length 1 also takes a single number or NumPy
//   scalar); converted to float32, all finite. Output: Tensor float32 [state_dim], robot units.
// - Decode, prompt: a str, or bytes (BIN) holding UTF-8; invalid UTF-8 is refused. A NumPy
//   str scalar is read as its str.
// - Decode, optional SEAM keys (OpenpiSeamKeys). A nil value counts as absent. Any other key
//   under "seam/" is refused, so a misspelt option cannot silently do nothing; every other
//   unknown key is ignored (clients send extras).
// - Errors are INVALID_ARGUMENT; the message starts with the key and says what was expected
//   and what came, e.g. "observation/state: missing (this bundle expects <f4 [8])". The first
//   bad key, in keys() order, then the SEAM keys, is reported.
// - DecodeFrame: a map whose only key is "batch" is a batched frame: a non-empty list of at
//   most `max_batch` observation maps, each decoded as above. The whole frame is refused at
//   its first bad row, the message prefixed with the element ("batch[3]: observation/state:
//   missing ..."); a batch over the limit names --openpi-max-batch. Any other map is one
//   observation.
// Thread-safety: an OpenpiObservationSpec is immutable after Create; Decode may run
// concurrently from any thread. Decode copies everything it keeps: the msgpack object need
// only live for the call. No function here throws (msgpack's convert() is never used).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <msgpack.hpp>

#include "common/status.h"
#include "seam/v1/policy.pb.h"

namespace seam {

// Which openpi client layout a bundle expects.
enum class OpenpiProfile { kGeneric, kLibero, kDroid, kAloha };

// "" and "generic" -> kGeneric; "libero", "droid", "aloha"; anything else INVALID_ARGUMENT
// naming the known names.
Result<OpenpiProfile> ParseOpenpiProfile(std::string_view name);
// "generic", "libero", "droid", "aloha".
const char* OpenpiProfileName(OpenpiProfile profile);

// One key a client sends: what the metadata frame advertises as "observation_keys", and what
// Decode reads.
struct OpenpiKey {
  enum class Kind { kImage, kState, kPrompt };

  std::string name;               // as documented: "observation/image", "images/cam_high"
  std::vector<std::string> path;  // the map keys to follow: {"observation/image"}, {"images", "cam_high"}
  Kind kind = Kind::kImage;
  std::string camera;          // kImage: the bundle camera it fills; empty: accepted and ignored
  std::vector<int64_t> shape;  // images {-1, -1, 3} (any size), state {n}, prompt {}
  std::string dtype;           // what clients should send: "|u1" images, "<f4" state, "str" prompt
  bool required = true;
  int state_offset = 0;  // kState: where its values start in the state vector
};

// Optional keys openpi's own transforms ignore, which a SEAM-aware client may add.
struct OpenpiSeamKeys {
  std::optional<int> executed;        // "seam/executed": actions the robot executed of the last chunk (int >= 0)
  std::optional<std::string> method;  // "seam/method": UTF-8 text, carried as is (the caller validates the name)
  bool reset = false;                 // "seam/reset": bool, or int 0 / 1
  std::optional<uint64_t> seed;       // "seam/seed": int >= 0
};

struct OpenpiDecoded {
  v1::Observation observation;
  OpenpiSeamKeys seam;
};

struct OpenpiDecodedFrame {
  bool batched = false;
  std::vector<OpenpiDecoded> rows;  // 1 for a single observation
};

class OpenpiObservationSpec {
 public:
  // `cameras`: the bundle's cameras in slot order; `state_dim`: its state size.
  static Result<OpenpiObservationSpec> Create(OpenpiProfile profile, const std::vector<std::string>& cameras,
                                              int state_dim);

  OpenpiProfile profile() const { return profile_; }
  int state_dim() const { return state_dim_; }
  // Images (bundle camera order), then state, then prompt.
  const std::vector<OpenpiKey>& keys() const { return keys_; }

  Result<OpenpiDecoded> Decode(const msgpack::object& map) const;
  // One frame, single (one row, batched false) or batched (its rows in order).
  Result<OpenpiDecodedFrame> DecodeFrame(const msgpack::object& root, int max_batch) const;

 private:
  OpenpiObservationSpec(OpenpiProfile profile, int state_dim, std::vector<OpenpiKey> keys)
      : profile_(profile), state_dim_(state_dim), keys_(std::move(keys)) {}

  OpenpiProfile profile_;
  int state_dim_;
  std::vector<OpenpiKey> keys_;
};

}  // namespace seam
