// Learning a pictorial-structure (part) model from images annotated with an
// object box and part locations (Felzenszwalb & Huttenlocher 2005; the fully
// supervised part of voc-release's training):
//   - the spatial model by maximum likelihood: per part, the mean and the
//     variance of its offset from its parent (in cells of its pyramid level)
//     give the anchor and the quadratic deformation cost of a Gaussian;
//   - the appearance by a linear SVM per filter (root at the object's scale,
//     parts at twice its resolution) on Felzenszwalb HOG, trained against
//     random windows of negative images and of displaced part windows, then
//     against the hard negatives the filter scores highest on the negative
//     images (hard-negative mining rounds);
//   - each filter's SVM score calibrated to log-odds (Platt scaling), so that
//     filter scores and Gaussian spring costs add up to a log-likelihood
//     ratio; the model's threshold is set from the training objects' scores
//     and the false detections on the negative images (PartTrainOptions).
// Features are read from the same pyramids the detector builds, so a
// trained model scores its training objects as DetectParts does.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/status.h"
#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/part_model.h"

namespace percept::recognition2d {

struct AnnotatedObject {
  std::string image_path;
  Box box;                               // image pixels
  std::vector<Eigen::Vector2d> parts;    // part centres, image pixels; one per part
};

struct PartTrainOptions {
  std::string name = "object";
  std::vector<std::string> part_names;  // one per annotated part (default part0, part1, ...)
  // Per part its parent part, -1 for the root filter (parents first); empty
  // = a star around the root.
  std::vector<int> parents;
  // Mixture components: the objects sorted by the aspect of their boxes and
  // cut into this many equal groups, one component trained on each (as
  // voc-release starts its mixtures); each needs 10 objects.
  int components = 1;
  // Training from boxes alone (the objects' part centres are not used) when
  // latent_parts > 0, after voc-release's latent training: a root filter is
  // trained on the boxes; latent_parts parts are put where that filter, read
  // at twice its resolution, has the most positive weight energy; then,
  // latent_rounds times, every training object's parts are placed where the
  // current model scores them best (response minus spring cost, within
  // latent_search cells of the anchor, the root held at the object's box)
  // and the model is retrained on those placements as on annotated ones,
  // filter by filter. Last, latent_joint_rounds rounds of voc-release's
  // latent SVM: the positives placed again by the current model, hard
  // negatives added from its best detections on the negative images, and one
  // SVM over every filter and spring of the component at once, calibrated to
  // a log-likelihood ratio. Unlike voc-release, the root's position and scale
  // are not latent (it stays at the object's box). The parts form a star.
  int latent_parts = 0;
  int latent_rounds = 2;
  int latent_search = 4;
  int latent_joint_rounds = 2;
  int root_cells = 6;        // the root filter's longer side, cells
  int part_cells = 4;        // each part filter's side, cells at twice the root's resolution
  double svm_c = 0.01;       // the SVM's cost of a margin violation
  int mining_rounds = 2;     // hard-negative rounds after the random negatives
  int random_negatives = 40;  // random windows per negative image and filter
  int hard_negatives = 40;   // the most confusing windows kept per negative image, filter and round
  int max_negative_side = 640;  // negative images are shrunk to this longer side (pixels)
  // The model's threshold is the higher of min_threshold (a log-likelihood
  // ratio: 0 = as likely the object as not) and the score exceeded by
  // false_detections_per_image detections per negative image.
  double min_threshold = 0.0;
  double false_detections_per_image = 0.5;
  double threshold_recall = 0.95;  // reported: the score this share of the training objects reaches
  int threads = 0;
};

struct PartTrainReport {
  int objects = 0;           // used for training
  int skipped = 0;           // unreadable, or no pyramid level fits the box
  int negative_images = 0;
  std::vector<int> negatives;          // per filter (root first, component by component): negative windows in the last round
  std::vector<double> training_error;  // per filter, as negatives: share of misclassified training windows
  double positive_median = 0;     // score of the training objects at their annotation
  double positive_threshold = 0;  // ... kept by threshold_recall of them
  double negative_threshold = 0;  // ... exceeded by false_detections_per_image on the negatives
};

// Needs at least 10 objects and one readable negative image.
StatusOr<PartModel> TrainPartModel(const std::vector<AnnotatedObject>& objects,
                                   const std::vector<std::string>& negative_images,
                                   const PartTrainOptions& options, PartTrainReport* report = nullptr);

// The face model's parts over the iBUG 68 points: groups of point indices
// (jaw sides and chin, brows, eyes, nose, mouth) and their names.
struct LandmarkGroups {
  std::vector<std::string> names;
  std::vector<std::vector<int>> points;
};
LandmarkGroups FaceLandmarkGroups();

// A face annotation from 68 points: the box of the points and each group's
// mean point.
AnnotatedObject FaceObject(const std::string& image_path, const Eigen::Matrix<double, Eigen::Dynamic, 2>& points,
                           const LandmarkGroups& groups);

// A part annotation file (`NAME.parts`, one object): a line `box X1 Y1 X2 Y2`
// (pixels, 0-based, x2 / y2 exclusive), then one line `NAME X Y` per part
// (its centre); blank lines and lines starting with '#' are skipped. The
// part names are returned in `names`; when `names` already holds some, the
// file must list the same parts in the same order. Errors name the file and
// line:col. With `box_only` (training with latent parts) a file may hold the
// box alone.
StatusOr<AnnotatedObject> ReadPartAnnotation(const std::string& path, const std::string& image_path,
                                             std::vector<std::string>* names, bool box_only = false);

// Average precision (VOC's area under the interpolated precision/recall
// curve) of scored boxes against ground-truth boxes per image at the given
// IoU; each truth matches at most one detection, best scores first.
struct ScoredBox {
  int image = 0;
  Box box;
  double score = 0;
};
double AveragePrecision(std::vector<ScoredBox> detections, const std::vector<std::vector<Box>>& truth,
                        double min_iou = 0.5, int* true_positives = nullptr);

}  // namespace percept::recognition2d
