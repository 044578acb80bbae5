// The leaderboard page's tables: rendered from the JSON embedded in the page
// (<script id="leaderboard-data">), sortable by a click on a column head. Shipped as package
// data beside page.css; maglev_gym.leaderboard.webpage inlines both into index.html.
(function(){
'use strict';
var data=JSON.parse(document.getElementById('leaderboard-data').textContent);
var SVGNS='http://www.w3.org/2000/svg',BAR_W=56;

// numbers to 3 significant digits (integers as they are, 1000 and over without an exponent);
// an interval's half-width to 2
function sig(v,digits){if(v===null||v===undefined||typeof v!=='number'||!isFinite(v))return 'n/a';
 if(Number.isInteger(v))return String(v);if(Math.abs(v)<1e-12)return '0';
 if(Math.abs(v)>=1000)return String(Math.round(Number(v.toPrecision(digits))));
 return v.toPrecision(digits);}
function fmt(v){return typeof v==='number'?sig(v,3):(v===null||v===undefined?'n/a':String(v));}
function sortValue(col,v){if(v===null||v===undefined)return null;
 if(col.kind==='ci')return (typeof v.mean==='number')?v.mean:null;
 if(col.kind==='keyed')return (typeof v.sort==='number')?v.sort:null;
 if(col.kind==='bool')return v?1:0;return v;}
function el(tag,cls,text){var e=document.createElement(tag);if(cls)e.className=cls;
 if(text!==undefined)e.textContent=text;return e;}
function svg(tag,attrs){var e=document.createElementNS(SVGNS,tag);
 Object.keys(attrs).forEach(function(k){e.setAttribute(k,String(attrs[k]));});return e;}

// an interval [lo, hi] around its mean, relative to the mean: the same relative scale down a
// column (axis.rel: the column's widest relative half-width fills the bar), so the bars compare
// the rows' uncertainty and even a narrow interval is visible; the mean is the dot
function bar(lo,hi,mean,axis){var s=svg('svg',{'class':'bar',width:BAR_W,height:12});
 if(typeof mean!=='number'||!axis||!(Math.abs(mean)>0))return s;
 var half=(BAR_W-4)/2,x=function(v){return 2+half+(v-mean)/(Math.abs(mean)*axis.rel)*half;};
 s.appendChild(svg('line',{x1:2,x2:BAR_W-2,y1:6,y2:6,stroke:'#ddd'}));
 var a=x(typeof lo==='number'?lo:mean),b=x(typeof hi==='number'?hi:mean);
 if(hi!==lo&&typeof lo==='number'){var w=Math.max(2,b-a);  // no interval (one value): the dot
  s.appendChild(svg('rect',{'class':'ci',x:(a+b-w)/2,y:3,width:w,height:6,fill:'#90caf9'}));
  s.appendChild(svg('line',{x1:a,x2:a,y1:1,y2:11,stroke:'#1565c0'}));
  s.appendChild(svg('line',{x1:b,x2:b,y1:1,y2:11,stroke:'#1565c0'}));}
 s.appendChild(svg('circle',{cx:x(mean),cy:6,r:2.5,fill:'#0d47a1'}));return s;}
function bounds(v){if(!v||typeof v.mean!=='number')return null;
 if(typeof v.low==='number')return [v.low,v.high];
 var c=(typeof v.ci95==='number')?v.ci95:0;return [v.mean-c,v.mean+c];}
function cell(col,row,verified,axis){var v=row[col.key],td=el('td',col.kind==='text'?'text':'');
 var sv=sortValue(col,v);td.setAttribute('data-key',col.key);
 td.setAttribute('data-sort',sv===null?'':String(sv));if(col.main===false)td.classList.add('more');
 if(col.key==='information'){td.appendChild(el('span','badge tier-'+v,String(v)));return td;}
 if(col.kind==='ci'){var bd=bounds(v),text;
  if(v&&typeof v.low==='number')text=fmt(v.mean)+' ['+fmt(v.low)+', '+fmt(v.high)+']';
  else text=fmt(v&&v.mean)+((v&&typeof v.ci95==='number')?' \u00b1 '+sig(v.ci95,2):'');
  td.appendChild(el('span','num',text));
  td.appendChild(bar(bd&&bd[0],bd&&bd[1],v&&v.mean,axis));return td;}
 if(col.kind==='keyed'){td.textContent=v?String(v.text):'n/a';return td;}
 td.textContent=col.kind==='bool'?(v?'yes':'no'):fmt(v);
 if(col.key==='agent'){var sw=el('span','swatch');sw.style.background=data.colors[v]||'#999';
  td.insertBefore(sw,td.firstChild);
  if(verified)td.appendChild(el('span','badge verified','verified'));}
 return td;}
function axes(table){var out={};table.columns.forEach(function(c){if(c.kind!=='ci')return;
 var rel=0;table.rows.forEach(function(r){var v=r[c.key],b=bounds(v);
  if(b&&Math.abs(v.mean)>0&&isFinite(b[0])&&isFinite(b[1]))
   rel=Math.max(rel,(v.mean-b[0])/Math.abs(v.mean),(b[1]-v.mean)/Math.abs(v.mean));});
 out[c.key]=(rel>0)?{rel:rel}:null;});return out;}
function render(id,table){var root=document.getElementById(id);if(!root)return;
 var tbl=el('table'),thead=el('thead'),tr=el('tr'),tbody=el('tbody');
 tbl.setAttribute('data-table',id);
 var order=table.rows.map(function(_,i){return i;}),state={key:null,dir:1},ax=axes(table);
 function body(){tbody.textContent='';order.forEach(function(i){var r=el('tr');
  r.setAttribute('data-index',String(i));table.columns.forEach(function(c){
   r.appendChild(cell(c,table.rows[i],table.verified[i],ax[c.key]));});tbody.appendChild(r);});}
 table.columns.forEach(function(c){var th=el('th',c.kind==='text'?'text':'',c.head);
  th.setAttribute('data-key',c.key);th.title=(c.title||c.head)+' (click to sort)';
  if(c.main===false)th.classList.add('more');
  th.addEventListener('click',function(){state.dir=(state.key===c.key)?-state.dir:1;
   state.key=c.key;order.sort(function(a,b){var x=sortValue(c,table.rows[a][c.key]),
    y=sortValue(c,table.rows[b][c.key]);if(x===null&&y===null)return a-b;
    if(x===null)return 1;if(y===null)return -1;
    var d=(typeof x==='number'&&typeof y==='number')?x-y:String(x).localeCompare(String(y));
    return d===0?a-b:state.dir*d;});
   Array.prototype.forEach.call(thead.querySelectorAll('th'),function(h){h.removeAttribute('aria-sort');});
   th.setAttribute('aria-sort',state.dir>0?'ascending':'descending');body();});
  tr.appendChild(th);});
 thead.appendChild(tr);tbl.appendChild(thead);tbl.appendChild(tbody);body();
 var hidden=table.columns.filter(function(c){return c.main===false;}).length;
 if(hidden){tbl.classList.add('compact');
  var btn=el('button','more-columns','show all columns (+'+hidden+')');
  btn.setAttribute('data-table',id);btn.type='button';
  btn.addEventListener('click',function(){var compact=tbl.classList.toggle('compact');
   btn.textContent=compact?'show all columns (+'+hidden+')':'show the chosen columns only';});
  root.appendChild(btn);}
 var wrap=el('div','wrap');wrap.appendChild(tbl);root.appendChild(wrap);}
render('main',data.tables.main);render('per_scenario',data.tables.per_scenario);
render('robustness',data.tables.robustness);render('recovery',data.tables.recovery);
render('stress',data.tables.stress);render('seed_spread',data.tables.seed_spread);
var prov=document.getElementById('provenance');
if(prov){var t=el('table','prov'),h=el('tr');
 ['agent','status','tier','spec','agent hash','created','commit','env version',
  'measured on (compute timings)','seeds'].forEach(function(k){h.appendChild(el('th','text',k));});
 t.appendChild(h);
 data.provenance.forEach(function(p){var r=el('tr');
  var a=el('td','text',p.agent);if(p.verified)a.appendChild(el('span','badge verified','verified'));
  r.appendChild(a);r.appendChild(el('td','text',p.status));
  var tier=el('td','text');tier.appendChild(el('span','badge tier-'+p.information,p.information));
  r.appendChild(tier);r.appendChild(el('td','text',p.spec+' ('+p.kind+')'));
  r.appendChild(el('td','text',p.agent_hash.slice(0,19)));r.appendChild(el('td','text',p.created));
  r.appendChild(el('td','text',p.commit?p.commit.slice(0,10):'n/a'));
  r.appendChild(el('td','text','maglev-gym '+p.env_version.maglev_gym+', env '+p.env_version.env));
  var hw=el('td','text hardware',(p.hardware.cpu||'?')+' ('+p.hardware.cores+' cores)');
  r.appendChild(hw);r.appendChild(el('td','text',p.seeds.join(',')));t.appendChild(r);});
 var w=el('div','wrap');w.appendChild(t);prov.appendChild(w);}
document.body.setAttribute('data-ready','1');
})();
